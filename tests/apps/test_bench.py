"""The benchmarks run and report their baselines (their numbers are checked by people, never in tests)."""

import re

from neuroflyer.apps.cli import main


def test_bench_env_reports_a_ratio_per_size(capsys):
    assert main(["bench", "env", "--num-envs", "32,64", "--steps", "3", "--repeats", "1"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert [r[0] for r in rows] == ["32", "64"]
    assert all(0 < float(r[3]) < 5 for r in rows)


def test_bench_train_reports_collection_and_update(capsys):
    assert main(["bench", "train", "--num-envs", "32", "--iterations", "1", "--torch-threads", "1"]) == 0
    out = capsys.readouterr().out
    assert "bare environment" in out and re.search(r"collection [\d,]+ steps/s .* update [\d,]+ steps/s", out)


def test_bench_lava_checks_parity_with_the_emulator(capsys):
    assert main(["bench", "lava", "--steps", "10", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "ms per Lava step" in out and "actions identical to the emulator closed loop: yes" in out


def test_benches_leave_torch_threads_as_they_found_them(capsys):
    import torch

    before = torch.get_num_threads()
    assert main(["bench", "train", "--num-envs", "32", "--iterations", "1", "--torch-threads", "1"]) == 0
    assert torch.get_num_threads() == before
