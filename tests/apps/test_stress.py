"""``eval --stress``: every row flown, written to stress.json and the Markdown table."""

import json

from neuroflyer.apps.stress import fly_suite, markdown, write
from neuroflyer.envs.stress import suite
from neuroflyer.netx.run_config import LavaOptions


def test_the_table_has_every_row(tmp_path):
    result = fly_suite(["pd"], [100000], tasks=("random",), progress=None, episode_length=20)
    json_path, md_path = write(result, tmp_path)
    table = md_path.read_text().splitlines()
    rows = [line for line in table if line.startswith("| ") and "---" not in line][1:]  # drop the header
    assert len(rows) == len(suite())
    for row, case in zip(rows, suite(), strict=True):
        assert row.startswith(f"| {case.title} | pd |")
    saved = json.loads(json_path.read_text())
    assert [r["case"] for r in saved["rows"]] == [c.name for c in suite()]
    assert all(r["tasks"]["random"]["num_episodes"] == 1 for r in saved["rows"])
    assert markdown(saved) == md_path.read_text()
    # The conditions reached the flights: the noisy row does not end where the nominal one does.
    by_case = {r["case"]: r["tasks"]["random"]["final_position_m"]["median"] for r in saved["rows"]}
    assert by_case["obs_noise_x1"] != by_case["nominal"]


def test_the_lava_options_reach_every_flight(monkeypatch):
    import neuroflyer.processes.backends as backends

    seen = []

    def fly_episodes(backend, env_cfg, seeds, path, k, options):
        seen.append(options)
        return backends_fly(backend, env_cfg, seeds, path, k, options)

    backends_fly = backends.fly_episodes
    monkeypatch.setattr(backends, "fly_episodes", fly_episodes)
    options = LavaOptions(input_path="netx", sdnn_model="netx", stall_s=5.0)
    fly_suite(["pd"], [100000], tasks=("random",), progress=None, episode_length=5, lava=options)
    assert len(seen) == len(suite()) and all(s is options for s in seen)
