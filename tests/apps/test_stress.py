"""The stress suite: every row flown, written to stress.json and the Markdown table."""

import json

from neuroflyer.apps.stress import CONDITIONS, markdown, run_suite, suite, write


def test_the_suite_has_nominal_each_condition_at_one_and_two_strengths_and_all_combined():
    names = [c.name for c in suite()]
    assert names[0] == "nominal" and names[-1] == "combined"
    assert names[1:-1] == [f"{c.key}_x{n}" for c in CONDITIONS for n in (1, 2)]
    combined = suite()[-1].overrides
    assert (
        combined["action_delay"] == 2 and combined["thrust_scale"] == 0.8 and combined["actuator_tau"] == 0.1
    )
    assert "mass_scale" not in combined  # the six figure conditions only


def test_the_table_has_every_row(tmp_path):
    result = run_suite(["pd"], [100000], tasks=("random",), progress=None, episode_length=20)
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
