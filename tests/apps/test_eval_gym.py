"""``neuroflyer eval --env NAME --actor FILE``: the ANN/SDNN table on a Gymnasium task, and its refusals."""

import json

import pytest

from neuroflyer.apps.cli import main
from neuroflyer.models.shipped import POLICIES

HOPPER = POLICIES / "gym" / "hopper_ppo.pt"
SHORT = ["--seeds", "2", "--calibration-episodes", "4", "--steps", "40"]


def test_the_report_column_counts_limits_reached_not_other_warnings():
    from neuroflyer.apps.eval_gym import report_limits

    layers = [
        {"peak_state": 1.0, "state_limit": 32.0},  # the input block: no messages of its own in the report
        {"peak_state": 33.0, "state_limit": 32.0, "peak_message": 9.0, "message_limit": 8.0},
        {"peak_state": 20.0, "state_limit": 32.0, "peak_message": 8.0, "message_limit": 8.0},
    ]
    warnings = [
        "on the check episodes, the thresholds [1, 3] add a p99 of 0.0254 to the open-loop action error"
    ]
    assert report_limits({"layers": layers, "warnings": warnings}) == 3
    assert report_limits({"layers": layers[:1], "warnings": warnings}) == 0


def test_the_paired_difference_is_per_seed_and_its_se_is_of_the_differences():
    from neuroflyer.apps.eval_gym import paired

    ann = {"mean": 200.0, "returns": [100.0, 300.0, 200.0]}  # the seeds differ by far more than the SDNN does
    sdnn = {"mean": 195.0, "returns": [95.0, 296.0, 194.0]}
    p = paired(sdnn, ann)
    assert p["mean"] == pytest.approx(-5.0) and p["fraction"] == pytest.approx(-0.025)
    assert p["se"] == pytest.approx(1.0 / 3**0.5)  # sd of (-5, -4, -6) is 1; the returns' own sd is 100


def test_the_ann_against_itself_resolves_a_steady_policy_and_not_one_that_falls():
    from neuroflyer.apps.eval_gym import self_agreement

    steady = [1000.0 + i % 3 for i in range(40)]  # every episode within 0.2 % of the others
    s = self_agreement(steady, 10)
    assert s["reach"] == 1.0 and 0.998 < s["low"] <= 1.0 <= s["high"] < 1.002
    assert s["episodes"] == 40 and s["n"] == 10 and s["target"] == 0.98
    falls = [3000.0] * 32 + [500.0] * 8  # one episode in five falls early
    f = self_agreement(falls, 10)
    assert 0.2 < f["reach"] < 0.9 and f["low"] < 0.9 and f["high"] > 1.1  # ten episodes cannot tell 98 %
    assert self_agreement(falls, 10) == f  # seeded: the same returns, the same figures
    with pytest.raises(ValueError, match="at least 20 returns"):
        self_agreement(falls[:19], 10)


def test_eval_env_prints_the_table_and_writes_its_figures(tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["eval", "--env", "Hopper-v4", "--actor", str(HOPPER), "--out", str(out), *SHORT]) == 0
    text = capsys.readouterr().out
    assert "| task | ANN | SDNN (% of ANN) | 8-bit-weight ANN (% of ANN) |" in text
    assert (
        "| Hopper-v4 |" in text
        and "seeds 100000-100001" in text
        and "calibration on seeds 1000000-1000003" in text
    )
    row = json.loads((out / "gym_eval.json").read_text())
    assert (
        row["episodes"] == 2 and row["steps_per_control"] >= 1 and row["held_out_seeds"] == [100000, 100001]
    )
    assert 0 < row["synops_fraction"] < 1 and row["dense_macs"] == 11 * 64 + 64 * 64 + 64 * 3
    assert row["ann"]["mean"] > row["random"]["mean"]  # the shipped actor hops; a random policy falls
    assert row["paired"]["mean"] == pytest.approx(row["sdnn"]["mean"] - row["ann"]["mean"])
    assert "Hopper-v4: SDNN - ANN per held-out seed" in text and "% of the ANN's mean" in text
    assert "Hopper-v4: the ANN against itself (8 episodes, 2 against 2 others)" in text
    assert row["ann_self"]["episodes"] == 8 and row["ann_self"]["low"] <= row["ann_self"]["high"]
    assert (
        "| file's weights, float (% of ANN) |" in text and row["floor_file"]["mean"] > row["random"]["mean"]
    )
    assert (out / "sdnn.net").stat().st_size > 0
    assert row["input_path"] == "host" and row["preroll_steps"] >= 0
    # --input-path reaches the emulator that flies the SDNN (its counts name the path it ran).
    from neuroflyer.apps.eval_gym import _fly_sdnn

    for path in ("host", "netx"):
        episodes, counts = _fly_sdnn(out / "sdnn.net", "Hopper-v4", [0], 10, path)
        assert episodes[0].counts["input_path"] == counts["input_path"] == path
    # A second run into the same --out refuses before flying, keeping what is there.
    before = (out / "gym_eval.json").read_bytes()
    assert main(["eval", "--env", "Hopper-v4", "--actor", str(HOPPER), "--out", str(out), *SHORT]) == 2
    assert "exists; give another --out or --overwrite" in capsys.readouterr().err
    assert (out / "gym_eval.json").read_bytes() == before


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--env", "Hopper-v4"], "--env needs --actor FILE"),
        (["--env", "NoSuchTask-v0", "--actor", str(HOPPER)], "Gymnasium environment 'NoSuchTask-v0'"),
        (
            ["--env", "HalfCheetah-v4", "--actor", str(HOPPER)],
            "the actor is 11 -> 3, but HalfCheetah-v4 has 17",
        ),
        (["--env", "Hopper-v4", "--actor", "missing.pt"], "actor file missing.pt does not exist"),
        (
            ["--env", "Hopper-v4", "--actor", str(HOPPER), "--seed-offset", "1000000"],
            "overlap the calibration seeds",
        ),
        (["--env", "Hopper-v4", "--actor", str(HOPPER), "--stress"], "--stress is an Astrobee option"),
        *[
            (["--env", "Hopper-v4", "--actor", str(HOPPER), *flag], f"{flag[0]} is an Astrobee option")
            for flag in (
                ["--sdnn-model", "netx"],
                ["--stall-timeout", "5"],
                ["--backends", "torch,lava-cpu"],
                ["--tasks", "undock"],
                ["--mass-scale", "1.2"],
                ["--steps-per-control", "2"],
                ["--workers", "2"],
                ["--partition", "kp"],
                ["--net", "x.net"],
                ["--no-figures"],
                ["--resume"],
            )
        ],
    ],
)
def test_bad_input_is_one_line_and_exit_2_before_anything_flies(tmp_path, capsys, args, message):
    out = tmp_path / "eval"
    assert main(["eval", *args, "--out", str(out), *SHORT]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("neuroflyer eval: ") and message in err and "\n" not in err, err
    assert not out.exists()


def _parsed(*argv):
    import argparse

    from neuroflyer.apps import evaluate

    parser = argparse.ArgumentParser()
    evaluate.configure(parser)  # eval's parser, its --env options included
    return parser.parse_args(list(argv))


def test_held_out_seeds_default_away_from_training_resets_and_astrobee_keeps_its_own(tmp_path):
    from neuroflyer.apps.eval_gym import checked
    from neuroflyer.apps.evaluate import plan_from_args
    from neuroflyer.envs.seeds import HELD_OUT_SEED0
    from neuroflyer.train.gym_config import GymTrainConfig

    gym = ["--env", "Hopper-v4", "--actor", str(HOPPER), "--seeds", "3"]
    plan = checked(_parsed(*gym, "--out", str(tmp_path / "a")))
    assert plan["held_out"] == [HELD_OUT_SEED0 + i for i in range(3)]
    # train --env resets env i with seed + i: the default held-out seeds are none of those.
    cfg = GymTrainConfig(env="Hopper-v4")
    assert not set(plan["held_out"]) & set(range(cfg.seed, cfg.seed + cfg.num_envs))
    assert not set(plan["held_out"]) & set(plan["calibration"])
    # --seed-offset, 0 included, is taken as given.
    plan = checked(_parsed(*gym, "--seed-offset", "0", "--out", str(tmp_path / "b")))
    assert plan["held_out"] == [0, 1, 2]
    # Astrobee's eval keeps its default, 0.
    assert plan_from_args(_parsed("--seeds", "2", "--out", str(tmp_path / "c"))).seeds == [0, 1]
    assert plan_from_args(
        _parsed("--seeds", "2", "--seed-offset", "7", "--out", str(tmp_path / "d"))
    ).seeds == [7, 8]


def test_a_file_that_is_not_an_actor_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    assert (
        main(["eval", "--env", "Hopper-v4", "--actor", str(bad), "--out", str(tmp_path / "o"), *SHORT]) == 2
    )
    assert "is not a readable actor file" in capsys.readouterr().err


def test_eval_env_with_finetune_rounds_prints_each_round_and_keeps_the_limits(tmp_path, capsys):
    out = tmp_path / "eval-ft"
    args = ["eval", "--env", "Hopper-v4", "--actor", str(HOPPER), "--out", str(out), *SHORT]
    assert main([*args, "--finetune-rounds", "1"]) == 0
    text = capsys.readouterr().out
    row = json.loads((out / "gym_eval.json").read_text())
    block = row["finetune"]
    assert row["finetune_rounds"] == 1 and len(block["history"]) == 2
    assert (
        f"finetune: kept round {block['kept_round']} of 1" in text and "  round 1: check error mean" in text
    )
    # Each round flew its own 4 episodes and the recipe's 8 check flights, never trained on.
    assert all(h["flight_episodes"] == 12 for h in block["history"])
    kept = block["history"][block["kept_round"]]
    if block["kept_round"]:  # a fine-tuned round is kept only clean and within the check margin
        assert kept["flight_violations"] == 0 and kept["flight_peak"] <= 0.9
    assert row["check_limit_violations"] == kept["violations_total"]
