"""Which model of the SDNN process each run configuration picks (Loihi 2's: tests/processes/test_loihi2_standin.py),
and the refusals of a model a backend cannot run."""

import dataclasses
from collections import Counter

import pytest

from neuroflyer.apps.cli import main
from neuroflyer.envs import eval_env_config
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.run_config import LavaOptions, check_sdnn_model, default_sdnn_model, sim_config
from neuroflyer.processes.closed_loop import build_graph

HOST = Counter(
    {
        ("MujocoEnv", "PyMujocoEnvModel"): 1,
        ("Quantize", "PyQuantizeModel"): 1,
        ("Dequantize", "PyDequantizeModel"): 1,
    }
)


def chosen(input_path: str, run_cfg) -> tuple[Counter, str]:
    """(process, model) pairs the compiler chose for the closed loop, and the SDNN process's model."""
    cfg = dataclasses.replace(eval_env_config("undock"), episode_length=2)
    graph = build_graph(DEFAULT_NET, cfg, 0, LavaOptions(input_path=input_path))
    executable = graph.env.compile(run_cfg)
    pairs = Counter((type(p).__name__, b.proc_model.__name__) for p, b in executable.proc_builders.items())
    return pairs, graph.net.model_class.__name__


def test_the_cpu_default_runs_the_whole_network_in_one_process():
    assert default_sdnn_model("lava-cpu") == "one-process"
    pairs, model = chosen("host", sim_config())
    assert model == "PySdnnModel"
    assert pairs == HOST + Counter({("Sdnn", "PySdnnModel"): 1}), sorted(pairs.items())


@pytest.mark.parametrize(
    ("input_path", "sigma_delta", "sigma_delta_model"),
    [("host", "chip", "PySigmaDeltaModelFixed"), ("netx", "corrected", "PySigmaDeltaModelFixedCorrected")],
)
def test_the_netx_option_expands_into_netx_blocks(input_path, sigma_delta, sigma_delta_model):
    pairs, model = chosen(input_path, sim_config(sigma_delta, sdnn_model="netx"))
    assert model == "SdnnNetxModel"
    blocks = Counter(
        {
            ("Dense", "PyDenseModelBitAcc"): 3,
            ("SigmaDelta", sigma_delta_model): 2,
            ("Sigma", "PySigmaModelFixed"): 1,
            **({("Delta", "PyDeltaModelFixed"): 1} if input_path == "netx" else {}),
        }
    )
    assert pairs == HOST + blocks, sorted(pairs.items())


def test_a_model_a_backend_cannot_run_is_refused_in_one_line():
    assert default_sdnn_model("loihi2") == "netx" == check_sdnn_model("loihi2", "netx")
    with pytest.raises(NetxError, match="on Loihi 2 the SDNN expands into netx's blocks") as info:
        check_sdnn_model("loihi2", "one-process")
    assert "\n" not in str(info.value)
    with pytest.raises(NetxError, match="unknown SDNN model 'fused'; choose one of one-process, netx"):
        check_sdnn_model("lava-cpu", "fused")
    with pytest.raises(NetxError, match="unknown SDNN model"):
        sim_config(sdnn_model="fused")


def test_fly_refuses_an_sdnn_model_for_a_backend_without_one(capsys):
    assert main(["fly", "--backend", "emulator", "--sdnn-model", "netx"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--sdnn-model" in err and "emulator" in err, err
