"""The stress suite: its rows, and every row flown under its own conditions by whoever flies."""

from neuroflyer.envs import fly
from neuroflyer.envs.stress import CONDITIONS, run_suite, suite
from neuroflyer.models.pd import PDController


def test_the_suite_has_nominal_each_condition_at_one_and_two_strengths_and_all_combined():
    names = [c.name for c in suite()]
    assert names[0] == "nominal" and names[-1] == "combined"
    assert names[1:-1] == [f"{c.key}_x{n}" for c in CONDITIONS for n in (1, 2)]
    combined = suite()[-1].overrides
    assert (
        combined["action_delay"] == 2 and combined["thrust_scale"] == 0.8 and combined["actuator_tau"] == 0.1
    )
    assert "mass_scale" not in combined  # the six figure conditions only


def test_each_row_is_flown_under_its_own_conditions():
    flown = []

    def fly_case(backend, env_cfg, seeds):
        flown.append((backend, env_cfg))
        return fly(PDController(env_cfg), env_cfg, seeds)

    cases = suite()[:3]  # nominal, action delay x1 and x2
    result = run_suite(
        fly_case, ["pd"], [100000], tasks=("random",), cases=cases, progress=None, episode_length=20
    )
    assert [r["case"] for r in result["rows"]] == [c.name for c in cases]
    assert [cfg.action_delay for _, cfg in flown] == [0, 2, 4]
    assert all(cfg.episode_length == 20 for _, cfg in flown)
    assert all(r["tasks"]["random"]["num_episodes"] == 1 for r in result["rows"])
