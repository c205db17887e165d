"""The loihi2 backend against a stand-in for lava-loihi (``tests/lava_loihi_standin``, on the path only inside
these tests): the adapters' shapes and message bits, ``Loihi2HwCfg``'s flags and callbacks, the board set-up
calls, the model each process is given, and the closed loop flown through the adapters (the chip's unsigned
24-bit output words decoded on the host) bit for bit as ``lava-cpu`` flies it. Each check fails on a fault
planted in the test. This checks the calls the project makes, not the chip."""

import dataclasses
import math
import sys
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from neuroflyer.apps.cli import main
from neuroflyer.envs import eval_env_config
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.loihi2 import Loihi2Options, apply_host, loihi2_session
from neuroflyer.netx.run_config import loihi2_available, loihi2_config
from neuroflyer.processes.closed_loop import build_graph, fly_lava_episodes

STANDIN = Path(__file__).resolve().parents[1] / "lava_loihi_standin"
BOARD_VARIABLES = ("PARTITION", "BOARD", "NXSDKHOST", "LOIHI_GEN")
EPISODE, SEED = 12, 5
CHIP_MODELS = Counter(
    {
        ("MujocoEnv", "PyMujocoEnvModel"): 1,
        ("Quantize", "PyQuantizeModel"): 1,
        ("PyToNxAdapter", "PyToNxAdapterModel"): 1,
        ("Dense", "NcModelDense"): 3,
        ("SigmaDelta", "NcModelSigmaDelta"): 2,
        ("Sigma", "NcModelSigma"): 1,
        ("NxToPyAdapter", "NxToPyAdapterModel"): 1,
        ("Dequantize", "PyDequantizeModel"): 1,
    }
)
"""(process, model) pairs ``Loihi2HwCfg`` must choose: the host's Python models, the chip's neurocore models (the
SDNN process expanded into netx's blocks, so no ``Sdnn`` model of its own)."""


@pytest.fixture
def standin(monkeypatch):
    """lava-loihi's chip-only modules, from the stand-in; the board set-up calls recorded instead of made."""
    # The compiler's table of model kinds is read without the stand-in, so that its neurocore models, which
    # are lava's CPU models underneath, compile and run as the Python models they are.
    import lava.magma.compiler.compiler  # noqa: F401

    monkeypatch.syspath_prepend(str(STANDIN))
    import lava.magma.core.run_configs as rc
    from lava.magma.core.model.c.model import CLoihiProcessModel
    from lava.magma.core.model.nc.model import AbstractNcProcessModel
    from lava.proc.embedded_io import spike
    from lava.utils import loihi

    # run_configs took these names (or its fall-backs) when it was first imported, without lava-loihi.
    monkeypatch.setattr(rc, "CLoihiProcessModel", CLoihiProcessModel, raising=False)
    monkeypatch.setattr(rc, "AbstractNcProcessModel", AbstractNcProcessModel)
    calls = []
    monkeypatch.setattr(loihi, "use_slurm_host", lambda **kw: calls.append(("slurm", kw)))
    monkeypatch.setattr(loihi, "use_ethernet_host", lambda **kw: calls.append(("ethernet", kw)))
    for name in BOARD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    spike.BUILT.clear()
    yield SimpleNamespace(spike=spike, calls=calls, rc=rc, loihi=loihi)
    _forget_standin()


def _forget_standin() -> None:
    """Drop the stand-in's modules, and the packages only it provides, as if lava-loihi had never been there."""

    def only_standin(module) -> bool:
        paths = [getattr(module, "__file__", None)]
        try:
            paths += list(getattr(module, "__path__", None) or [])
        except TypeError:  # not a package path
            return False
        paths = [str(p) for p in paths if p]
        return bool(paths) and all(p.startswith(str(STANDIN)) for p in paths)

    for name in [n for n, m in list(sys.modules.items()) if n.startswith("lava.") and only_standin(m)]:
        del sys.modules[name]
        parent, _, child = name.rpartition(".")
        if parent in sys.modules and getattr(sys.modules[parent], child, None) is not None:
            delattr(sys.modules[parent], child)


def check_loihi2_path(standin) -> None:
    """Every check of the loihi2 path in order; the first that fails raises ``AssertionError``."""
    cfg = dataclasses.replace(eval_env_config("undock"), episode_length=EPISODE)
    # 1. The graph: host Delta encoder -> PyToNxAdapter(16 bits) -> netx (Input block skipped) ->
    #    NxToPyAdapter(24 bits) -> 24-bit sign extension.
    graph = build_graph(DEFAULT_NET, cfg, SEED, "loihi2")
    to_chip, from_chip = graph.adapters
    assert type(to_chip).__name__ == "PyToNxAdapter", "stage 1: input adapter"
    assert to_chip.proc_params["shape"] == (12,) and to_chip.proc_params["num_message_bits"] == 16, "stage 1"
    assert type(from_chip).__name__ == "NxToPyAdapter", "stage 1: output adapter"
    assert (
        from_chip.proc_params["shape"] == (6,) and from_chip.proc_params["num_message_bits"] == 24
    ), "stage 1"
    assert to_chip.inp in graph.quantize.out.out_connections and graph.net.inp in to_chip.out.out_connections
    assert from_chip.inp in graph.net.out.out_connections
    assert graph.dequantize.inp in from_chip.out.out_connections
    assert graph.quantize.proc_params["delta_encode"] and graph.dequantize.proc_params["sign_extend"]
    # 2. The run configuration: netx's SubProcessModels, the profilers as callbacks (only when profiling).
    n = graph.num_steps
    with loihi2_session(Loihi2Options(partition="kp"), profile=True):
        run_cfg, prof = loihi2_config(n)
    assert isinstance(run_cfg, standin.rc.Loihi2HwCfg), "stage 2: run config"
    assert run_cfg.select_sub_proc_model is True, "stage 2: select_sub_proc_model"
    assert run_cfg.callback_fxs == [prof.power, prof.execution_time], "stage 2: callbacks"
    assert prof.power.kwargs == {"num_steps": n}
    bins = {"t_start": 1, "t_end": n, "buffer_size": min(n, 1024), "bin_size": math.ceil(n / 1024)}
    assert prof.execution_time.kwargs == bins
    figures = prof.summary()["loihi2"]
    assert figures["num_chips"] == 8 and figures["chip_us_per_step"] == 250.0
    assert figures["total_power_w"] == pytest.approx(1.25 - 7 * 0.1)  # the 7 idle chips' static draw removed
    with loihi2_session(Loihi2Options(partition="kp"), profile=False):
        timing_cfg, none = loihi2_config(n)
    assert none is None and timing_cfg.callback_fxs == [] and timing_cfg.select_sub_proc_model is True
    # 3. The board: SLURM by partition or board, or an Ethernet host, with the chip generation.
    apply_host(Loihi2Options(partition="kp", loihi_gen="N3C1"))
    apply_host(Loihi2Options(host="10.1.2.3"))
    gen = standin.loihi.ChipGeneration
    assert standin.calls == [
        ("slurm", {"partition": "kp", "board": None, "loihi_gen": gen.N3C1}),
        (
            "ethernet",
            {
                "host_address": "10.1.2.3",
                "host_binary_path": "nxcore/bin/nx_driver_server",
                "loihi_gen": gen.N3B3,
            },
        ),
    ], "stage 3: board set-up"
    # 4. The model each process is given: the SDNN process expands into netx's blocks, on neurocore models.
    executable = graph.env.compile(timing_cfg)
    chosen = Counter((type(p).__name__, b.proc_model.__name__) for p, b in executable.proc_builders.items())
    assert type(graph.net).__name__ == "Sdnn", "stage 4: the SDNN process"
    ran = getattr(graph.net.model_class, "__name__", None)
    assert ran == "SdnnNetxModel", f"stage 4: the SDNN process on the chip ran {ran}, not netx's blocks"
    assert chosen == CHIP_MODELS, f"stage 4: model selection {sorted(chosen.items())}"
    # 5. The closed loop through the adapters, bit for bit as lava-cpu.
    with loihi2_session(Loihi2Options(partition="kp"), profile=False):
        chip = fly_lava_episodes("loihi2", DEFAULT_NET, cfg, [SEED])[0]
    cpu = fly_lava_episodes("lava-cpu", DEFAULT_NET, cfg, [SEED])[0]
    assert (
        chip.actions.shape == (EPISODE, 6) and chip.timing["input_path"] == cpu.timing["input_path"] == "host"
    )
    assert np.array_equal(chip.actions, cpu.actions), f"stage 5: {np.abs(chip.actions - cpu.actions).max()}"
    assert (cpu.actions < 0).any() and np.ptp(cpu.actions) > 0.01, "a comparison that cannot fail"


def test_the_loihi2_path_against_the_standin(standin):
    assert loihi2_available()
    check_loihi2_path(standin)


def _wider_input_messages(standin, monkeypatch):
    class Wider(standin.spike.PyToNxAdapter):
        def __init__(self, **kwargs):
            super().__init__(**{**kwargs, "num_message_bits": 24})

    monkeypatch.setattr(standin.spike, "PyToNxAdapter", Wider)


def _no_sub_process_models(standin, monkeypatch):
    real = standin.rc.Loihi2HwCfg

    class Flat(real):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **{**kwargs, "select_sub_proc_model": False})

    monkeypatch.setattr(standin.rc, "Loihi2HwCfg", Flat)


def _python_models_first(standin, monkeypatch):
    from lava.magma.core.model.py.model import AbstractPyProcessModel

    def order(self, models):
        return [i for i, m in enumerate(models) if issubclass(m, AbstractPyProcessModel)]

    monkeypatch.setattr(standin.rc.Loihi2HwCfg, "_order_according_to_resources", order)


def _one_process_sdnn_on_the_chip(standin, monkeypatch):
    from neuroflyer.processes.sdnn.models import PySdnnModel
    from neuroflyer.processes.sdnn.process import Sdnn

    real = loihi2_config

    def one_process(num_steps):
        cfg, profilers = real(num_steps)
        cfg.exception_proc_model_map[Sdnn] = PySdnnModel  # the CPU model, on the chip's configuration
        return cfg, profilers

    monkeypatch.setattr(sys.modules[__name__], "loihi2_config", one_process)


def _no_sign_extension(standin, monkeypatch):
    from neuroflyer.netx import fixed_point

    monkeypatch.setattr(fixed_point, "chip_dequantizer", lambda: lambda y: np.asarray(y, float) / 2**18)


FAULTS = {
    "adapter-message-bits": (_wider_input_messages, "stage 1"),
    "run-config-flag": (_no_sub_process_models, "stage 2: select_sub_proc_model"),
    "model-selection": (_python_models_first, "stage 4: model selection"),
    "one-process-sdnn-on-the-chip": (_one_process_sdnn_on_the_chip, "stage 4: the SDNN process on the chip"),
    "no-sign-extension": (_no_sign_extension, "stage 5"),
}


@pytest.mark.parametrize(
    "fault",
    [pytest.param(f, marks=pytest.mark.slow) if f == "no-sign-extension" else f for f in FAULTS],
)
def test_each_planted_fault_fails_the_check(standin, monkeypatch, fault):
    plant, stage = FAULTS[fault]
    plant(standin, monkeypatch)
    with pytest.raises(AssertionError, match=stage):
        check_loihi2_path(standin)


def _nothing_compiles(monkeypatch):
    from lava.magma.core.process.process import AbstractProcess

    def refuse(self, *args, **kwargs):
        raise AssertionError("compiled although the run was refused")

    monkeypatch.setattr(AbstractProcess, "compile", refuse)


@pytest.mark.skipif(loihi2_available(), reason="lava-loihi is installed here")
def test_fly_loihi2_without_lava_loihi_refuses_before_compiling(monkeypatch, capsys):
    _nothing_compiles(monkeypatch)
    assert main(["fly", "--backend", "loihi2", "--partition", "kp"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "needs lava-loihi" in err, err


@pytest.mark.parametrize(
    "command",
    [
        ["fly", "--backend", "loihi2"],
        ["eval", "--backends", "loihi2"],
        ["verify", str(DEFAULT_NET), "--backend", "loihi2"],
        ["bench", "lava", "--backend", "loihi2"],
        ["demo", "--backend", "loihi2"],
        ["preflight", "--backend", "loihi2"],
    ],
    ids=lambda c: c[0] if c[0] != "bench" else "bench-lava",
)
def test_loihi2_with_the_standin_and_no_board_refuses_naming_the_option(
    standin, monkeypatch, capsys, command
):
    _nothing_compiles(monkeypatch)
    assert main(command) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert all(
        word in err for word in ("--partition", "--board", "--loihi-host", "PARTITION", "NXSDKHOST")
    ), err
    assert standin.calls == [], "a board was selected"


PILOTNET_GT = Path(__file__).resolve().parents[3] / "shared" / "peer" / "lavadl_pilotnet_sdnn_gt"


@pytest.mark.slow
@pytest.mark.skipif(
    not (PILOTNET_GT / "output.npy").is_file(), reason=f"{PILOTNET_GT} not found (shared/ folder)"
)
def test_verify_runs_lava_dls_hardware_test_through_the_standin(standin, capsys):
    args = ["verify", str(PILOTNET_GT / "network.net"), "--input", str(PILOTNET_GT / "act0.npy")]
    args += ["--expect", str(PILOTNET_GT / "output.npy"), "--skip-layers", "1", "--backend", "loihi2"]
    assert main([*args, "--partition", "kp"]) == 0
    out = capsys.readouterr().out
    assert "Lava: largest |Lava - expected| difference: 0 integer units" in out, out
    kinds = [type(a).__name__ for a in standin.spike.BUILT]
    assert kinds == ["PyToN3ConvAdapter", "NxToPyAdapter"], kinds
    assert [a.proc_params["num_message_bits"] for a in standin.spike.BUILT] == [16, 24]
    assert standin.calls == [
        ("slurm", {"partition": "kp", "board": None, "loihi_gen": standin.loihi.ChipGeneration.N3B3})
    ]


def test_a_board_lava_cannot_reach_is_one_line(standin, monkeypatch, capsys):
    def no_slurm(**kwargs):
        raise ValueError("Attempting to use SLURM for Loihi but SLURM controller is not available.")

    monkeypatch.setattr(standin.loihi, "use_slurm_host", no_slurm)
    _nothing_compiles(monkeypatch)
    assert main(["fly", "--backend", "loihi2", "--partition", "kp"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "selecting the Loihi 2 board (--partition kp) failed" in err, err
