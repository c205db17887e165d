"""The benchmarks run and report their baselines (their numbers are checked by people, never in tests)."""

import re

import numpy as np
import pytest

from neuroflyer.apps.cli import main


def test_bench_env_reports_a_ratio_per_size(capsys):
    assert main(["bench", "env", "--num-envs", "32,64", "--steps", "3", "--repeats", "1"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert [r[0] for r in rows] == ["32", "64"]
    for _, raw, env, ratio in rows:  # the ratio printed is the environment's rate over the baseline's
        raw, env = (float(v.replace(",", "")) for v in (raw, env))
        assert float(ratio) == pytest.approx(env / raw, abs=0.006)


class FakeClock:
    """``time.perf_counter`` that only the benched functions advance: each takes exactly ``cost`` seconds."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def work(self, cost: float, spikes: dict | None = None):
        calls = []

        def fn():
            calls.append(1)
            self.now += (spikes or {}).get(len(calls), cost)

        return fn


def test_the_env_bench_finds_a_known_ratio_and_keeps_the_best_repeat(monkeypatch):
    from neuroflyer.apps import bench_env

    clock = FakeClock()
    monkeypatch.setattr(bench_env.time, "perf_counter", clock)
    fast = clock.work(0.001)
    # Three times slower, and the first measured repeat (calls 2-11, after the warm-up call) hit a slow spell.
    slow = clock.work(0.003, spikes={n: 0.05 for n in range(2, 12)})
    raw_rate, slow_rate = bench_env._best_rates([fast, slow], n_envs=16, steps=10, repeats=3)
    assert raw_rate == pytest.approx(16 / 0.001)
    assert slow_rate / raw_rate == pytest.approx(1 / 3)


def test_bench_train_reports_collection_and_update(capsys):
    assert main(["bench", "train", "--num-envs", "32", "--iterations", "1", "--torch-threads", "1"]) == 0
    out = capsys.readouterr().out
    assert "bare environment" in out and re.search(r"collection [\d,]+ steps/s .* update [\d,]+ steps/s", out)


def _ms(out: str, start: str) -> float:
    line = next(line for line in out.splitlines() if line.startswith(start))
    return float(re.search(r": ([\d.]+) ms per Lava step", line).group(1))


def test_bench_lava_times_both_sdnn_graphs_and_the_floor_and_checks_their_parity(capsys):
    assert main(["bench", "lava", "--steps", "10", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    one = _ms(out, "lava-cpu graph, SDNN one-process")
    netx = _ms(out, "lava-cpu graph, SDNN netx")
    ring = _ms(out, "ring of 4 trivial Python processes")
    ring_netx = _ms(
        out, "ring of 9 trivial Python processes"
    )  # env, quantize, 3 x (Dense, neuron), dequantize
    ratios = re.search(
        r"one-process / netx graph: ([\d.]+); one-process / ring of 4: ([\d.]+); "
        r"the floor's own ratio, ring of 4 / ring of 9: ([\d.]+) ",
        out,
    )
    assert ratios, out
    assert "target" not in out  # measured ratios only, no goals from an issue
    assert float(ratios.group(1)) == pytest.approx(one / netx, abs=0.006)
    assert float(ratios.group(2)) == pytest.approx(one / ring, abs=0.006)
    assert float(ratios.group(3)) == pytest.approx(ring / ring_netx, abs=0.006)
    assert "actions of the one-process and netx graphs identical: yes" in out
    assert "actions identical to the emulator closed loop: yes" in out


def test_bench_lava_fails_when_the_graphs_fly_differently(capsys, monkeypatch):
    from neuroflyer.processes.sdnn.models import PySdnnModel

    def off_by_one(self):  # the forked model process inherits it
        self.out.send(self.emulator.step(self.inp.recv()[None])[0] + 1000)

    monkeypatch.setattr(PySdnnModel, "run_spk", off_by_one)
    assert main(["bench", "lava", "--steps", "3", "--repeats", "1"]) == 1
    out = capsys.readouterr().out
    assert "actions of the one-process and netx graphs identical: NO" in out


def test_benches_leave_torch_threads_as_they_found_them(capsys):
    import torch

    before = torch.get_num_threads()
    assert main(["bench", "train", "--num-envs", "32", "--iterations", "1", "--torch-threads", "1"]) == 0
    assert torch.get_num_threads() == before


def test_publish_keeps_one_section_per_benchmark_in_their_order(tmp_path):
    from neuroflyer.apps.bench import publish_section

    page = tmp_path / "benchmarks.md"
    publish_section(page, "lava", "bench lava", "2.0 ms per Lava step")
    publish_section(page, "env", "bench env", "ratio 0.78")
    publish_section(page, "lava", "bench lava --steps 50", "1.9 ms per Lava step")
    text = page.read_text()
    assert text.count("## bench lava") == 1 and "1.9 ms per Lava step" in text and "2.0 ms" not in text
    assert text.index("## bench env") < text.index("## bench lava")  # BENCHES order, not publication order
    assert "`neuroflyer bench lava --steps 50`" in text


def test_bench_inference_reports_act_beside_torch_and_the_network_step(capsys):
    args = ["bench", "inference", "--lava-steps", "20", "--seconds", "0.05", "--batch", "32"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "one thread each: torch's intra-op threads and numpy's BLAS" in out
    rates = {}
    for name in (
        "emulator, batch 1",
        "SdnnPolicy.act, batch 1",
        "SdnnPolicy.act, batch 32",
        "torch float actor, batch 32",
    ):
        line = next(line for line in out.splitlines() if line.startswith(name + " "))
        rates[name] = float(line[len(name) :].split()[0].replace(",", ""))
        assert rates[name] > 0, line
    ratios = re.search(
        r"network step at batch 1\): ([\d.]+); act's actions/s at batch 32 / torch's: ([\d.]+)", out
    )
    assert ratios, out
    k = int(re.search(r"K = (\d+) Lava steps", out).group(1))
    # The printed ratios are the rows' own (rounded as printed).
    want = rates["emulator, batch 1"] / (k * rates["SdnnPolicy.act, batch 1"])
    assert float(ratios.group(1)) == pytest.approx(want, rel=0.02, abs=0.006)
    want = rates["SdnnPolicy.act, batch 32"] / rates["torch float actor, batch 32"]
    assert float(ratios.group(2)) == pytest.approx(want, rel=0.02, abs=0.0006)


def test_the_timed_walk_goes_there_and_back_without_a_jump():
    from neuroflyer.apps.bench_inference import there_and_back

    walk = there_and_back(5)
    assert walk.tolist() == [0, 1, 2, 3, 4, 3, 2, 1]
    lap = np.r_[walk, walk[:1]]  # cycled: the last point leads back to the first
    assert np.abs(np.diff(lap)).max() == 1
