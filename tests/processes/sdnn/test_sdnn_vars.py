"""The SDNN process's Vars: Lava's own ``Monitor`` reads a hidden layer's state step by step, under the
one-process model and under netx's blocks (whose neuron Vars the process aliases), and it equals the emulator's;
the count Vars equal the emulator's counts (one-process model; netx's blocks count nothing)."""

import numpy as np
import pytest

from neuroflyer.lava_runtime import run_graph
from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.network import load_network
from neuroflyer.netx.run_config import sim_config
from neuroflyer.netx.validate import load_astrobee_sdnn
from neuroflyer.processes.sdnn.process import COUNT_VARS, Sdnn


def inputs(skip_layers: int, steps: int = 40) -> np.ndarray:
    """Quantized held observations into the Input block (skip 0), or graded spikes into the first Dense (skip 1),
    some of them beyond 16 bits so that the limit counts have something to count."""
    rng = np.random.default_rng(11)
    if skip_layers == 0:
        obs = np.repeat(rng.normal(scale=0.6, size=(steps // 4, 12)), 4, axis=0)
        return load_astrobee_sdnn(DEFAULT_NET)[1].codec.quantize(obs)[0]
    x = rng.integers(-(1 << 14), 1 << 14, size=(steps, 12)) * (rng.random((steps, 12)) < 0.3)
    x[::9, 0] = 1 << 16
    return x.astype(np.int32)


def run_monitored(x: np.ndarray, skip_layers: int, sdnn_model: str, probed: list[str], read_counts: bool):
    """Run ``Sdnn`` on ``x`` with a Lava ``Monitor`` on each Var of ``probed``; return ({Var: (T, n)}, counts)."""
    from lava.proc.io import sink, source
    from lava.proc.monitor.process import Monitor

    net = Sdnn(net_config=DEFAULT_NET, skip_layers=skip_layers)
    steps = len(x)
    src = source.RingBuffer(data=x.T.astype(np.int32))
    out = sink.RingBuffer(shape=net.out.shape, buffer=steps)
    src.s_out.connect(net.inp)
    net.out.connect(out.a_in)
    monitors = {}
    for name in probed:
        monitors[name] = Monitor()
        monitors[name].probe(getattr(net, name), steps)

    def read():
        seen = {n: m.get_data()[net.name][n] for n, m in monitors.items()}
        counts = {n: getattr(net, n).get() for n in COUNT_VARS} if read_counts else None
        return seen, counts

    rings = {source.RingBuffer: source.PySendModelFixed, sink.RingBuffer: sink.PyReceiveModelFixed}
    (seen, counts), _ = run_graph(net, sim_config(extra=rings, sdnn_model=sdnn_model), steps, read)
    return net, seen, counts


def emulator_states(x: np.ndarray, skip_layers: int):
    """The emulator's layer states after each step, {Var name: (T, n)}, and the emulator."""
    net = load_network(DEFAULT_NET, first_layer=skip_layers)
    emu = Emulator(net)
    from neuroflyer.netx.emulator_counts import layer_names

    labels = layer_names(net)
    trace: dict[str, list] = {}
    for row in x:
        emu.step(row[None])
        for label, state in zip(labels, emu.layer_states(), strict=True):
            for field, value in state.items():
                trace.setdefault(f"{field}_{label}", []).append(value)
    return {k: np.stack(v) for k, v in trace.items()}, emu


@pytest.mark.parametrize(
    ("skip_layers", "sdnn_model", "probed"),
    [
        (1, "one-process", ["sigma_dense1", "act_dense2", "residue_dense2", "sigma_output"]),
        (1, "netx", ["sigma_dense1", "act_dense2", "residue_dense2", "sigma_output"]),
        (0, "netx", ["act_input", "residue_input", "act_dense1"]),
    ],
)
def test_a_monitor_reads_a_hidden_layer_as_the_emulator_holds_it(skip_layers, sdnn_model, probed):
    x = inputs(skip_layers)
    _, seen, _ = run_monitored(x, skip_layers, sdnn_model, probed, read_counts=False)
    ref, _ = emulator_states(x, skip_layers)
    for name in probed:
        assert seen[name].shape == ref[name].shape, name
        assert np.array_equal(seen[name], ref[name]), f"{name}: {np.abs(seen[name] - ref[name]).max()}"
    hidden = next(n for n in probed if "dense" in n)
    assert np.ptp(ref[hidden]) > 1000 and len({r.tobytes() for r in ref[hidden]}) > 10, "a live hidden layer"


def test_the_count_vars_are_the_emulators_counts_step_by_step():
    x = inputs(1)
    net, seen, counts = run_monitored(x, 1, "one-process", ["messages"], read_counts=True)
    _, emu = emulator_states(x, 1)
    messages, synops = emu.activity_totals()
    limits = emu.limit_violations()
    assert net.layer_names == ["dense1", "dense2", "output"]
    assert np.array_equal(counts["messages"], messages) and np.array_equal(counts["synops"], synops)
    assert np.array_equal(counts["messages_over_16bit"], limits.messages[:, 0])
    assert np.array_equal(counts["states_over_24bit"], limits.states[:, 0])
    assert counts["messages_over_16bit"][0] >= 5, "the inputs of 2**16 overflow dense1"
    assert 0 < messages[0] < 40 * 64, "dense1 sent some messages, not all"
    # The Monitor saw the counts grow step by step, ending where .get() reads them.
    assert np.array_equal(seen["messages"][-1], messages) and (np.diff(seen["messages"], axis=0) >= 0).all()
    assert len(np.unique(seen["messages"][:, 0])) > 5


def test_a_layer_the_network_lacks_has_an_empty_var_and_no_state_vars():
    net = Sdnn(net_config=DEFAULT_NET, skip_layers=1)
    assert net.act_input.shape == (0,) and net.sigma_dense3.shape == (0,)
    assert set(net.state_vars("dense1")) == {"sigma", "act", "residue"} and net.sigma_dense1.shape == (64,)
    assert set(net.state_vars("output")) == {"sigma"} and net.sigma_output.shape == (6,)
    with pytest.raises(NetxError, match="no layer 'input'"):
        net.state_vars("input")
