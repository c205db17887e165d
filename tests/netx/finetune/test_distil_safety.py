"""The finetune stage keeps the limits beyond what it trained on (``netx.finetune.distil``): a round is kept
only with no violation and within ``check_margin`` of the limits in its own and its check flights, the kept
network flies an unseen episode inside the limits, and a round whose check flights break them is refused."""

import numpy as np
import pytest
from toy_loop import RECIPE as TOY
from toy_loop import SIZES, Flown, actor, batch_of, toy_rollout

from neuroflyer.netx.convert import convert_actor
from neuroflyer.netx.finetune.distil import best_round
from neuroflyer.netx.recipe import DEFAULT

RECIPE = TOY.replace(finetune_rounds=2, finetune_check_episodes=3)
"""``toy_loop.RECIPE`` with 3 check flights a round (a batch the rollout's own 2 never have)."""


@pytest.fixture(scope="module")
def calibration():
    return toy_rollout(Flown(actor(), 4), seed=1)


@pytest.fixture(scope="module")
def tuned(calibration, tmp_path_factory):
    batches = []

    def rollout(controller):
        batches.append(batch_of(controller))
        return toy_rollout(controller)

    path = tmp_path_factory.mktemp("safety") / "tuned.net"
    return convert_actor(actor(), calibration, path, RECIPE, rollout=rollout), batches


def test_every_round_is_judged_on_its_own_and_its_check_flights(tuned):
    converted, batches = tuned
    history = converted.meta.report["finetune"]["history"]
    # Per round: its own flights (2 robots), then the check flights (3), never trained on.
    assert batches == [2, 3] * (RECIPE.finetune_rounds + 1)
    assert all(h["flight_episodes"] == 5 and 0 <= h["flight_peak"] for h in history)
    kept = history[converted.meta.report["finetune"]["kept_round"]]
    assert kept["round"] >= 1  # the toy's coarse threshold leaves an error that fine-tuning lowers
    assert kept["flight_violations"] == 0 and kept["violations_total"] == 0
    assert max(kept["flight_peak"], kept["peak_fraction"]) <= RECIPE.check_margin


def test_the_kept_network_flies_an_unseen_episode_inside_the_limits(tuned):
    from neuroflyer.netx import fixed_point as fp
    from neuroflyer.netx.finetune.netx_file import chip_controller, read_params

    params, meta = read_params(tuned[0].path)
    controller = chip_controller(params, 4, meta.sigma_delta_model, track_peaks=True)
    toy_rollout(controller, steps=120, seed=11)  # a seed, length and batch no round flew
    assert sum(r["limit_violations"] for r in controller.episode_counts()) == 0
    peaks = controller.emulator.peaks()
    assert peaks["message"].max() < fp.MESSAGE_LIMIT and peaks["state"][1:].max() < fp.STATE_LIMIT


def test_a_round_whose_check_flights_break_a_limit_is_refused(calibration, tmp_path):
    def rollout(controller):
        if batch_of(controller) == RECIPE.finetune_episodes:
            return toy_rollout(controller)
        # The check flights: every entry swings between the extremes each control step, far beyond the
        # per-step changes trained on.
        controller.reset()
        seen = [np.full((3, SIZES[0]), 50.0 * (-1) ** t) for t in range(40)]
        for x in seen:
            controller(x)
        return np.stack(seen, axis=1)

    plain = convert_actor(actor(), calibration, tmp_path / "plain.net", RECIPE.replace(finetune_rounds=0))
    tuned = convert_actor(actor(), calibration, tmp_path / "t.net", RECIPE, rollout=rollout)
    history = tuned.meta.report["finetune"]["history"]
    assert all(h["flight_violations"] > 0 for h in history[1:])
    assert tuned.meta.report["finetune"]["kept_round"] == 0
    assert tuned.meta.report["check"]["action_error"] == plain.meta.report["check"]["action_error"]


def test_a_round_is_kept_only_clean_and_within_the_margin():
    base = {"round": 0, "error_mean": 0.05, "violations_total": 0, "score": 100.0, "flight_violations": 4}
    better = {"error_mean": 0.03, "violations_total": 0, "score": 100.0, "flight_violations": 0}
    rounds = [
        base,
        {**better, "round": 1, "flight_peak": 0.95, "peak_fraction": 0.5},  # too near a limit in flight
        {**better, "round": 2, "flight_peak": 0.5, "peak_fraction": 0.95},  # too near on the check episodes
        {**better, "round": 3, "flight_peak": 0.5, "flight_violations": 1},  # one violation in flight
    ]
    assert best_round(rounds, 0.9) == 0  # round 0, though it violates, is the fallback
    rounds.append({**better, "round": 4, "flight_peak": 0.85, "peak_fraction": 0.6})
    assert best_round(rounds, 0.9) == 4
    assert best_round(rounds, 0.8) == 0


def test_a_clean_round_beats_a_round_0_that_breaks_a_limit_whatever_its_score():
    clean = {"violations_total": 0, "flight_violations": 0, "flight_peak": 0.6, "peak_fraction": 0.5}
    rounds = [
        {"round": 0, "error_mean": 0.05, "violations_total": 0, "score": 100.0, "flight_violations": 13},
        {**clean, "round": 1, "error_mean": 0.07, "score": 90.0},  # worse error and score, but clean
        {**clean, "round": 2, "error_mean": 0.06, "score": 80.0},
    ]
    assert best_round(rounds, 0.9) == 1  # the clean round of the best score
    unscored = [{k: v for k, v in h.items() if k != "score"} for h in rounds]
    assert best_round(unscored, 0.9) == 2  # without scores, of the smallest error
    rounds[0]["flight_violations"] = 0  # a clean round 0: the rounds must beat it on error and score
    assert best_round(rounds, 0.9) == 0
    rounds.append({**clean, "round": 3, "error_mean": 0.04, "score": 99.5})  # within SCORE_SLACK of 100
    assert best_round(rounds, 0.9) == 3


@pytest.mark.parametrize(
    "field, bad, says",
    [
        ("finetune_check_episodes", -1, "finetune check episodes must be an integer >= 0"),
        ("finetune_check_episodes", 2.0, "finetune check episodes must be an integer >= 0"),
        ("finetune_margin", 0.0, r"finetune margin must be a number in \(0, 1\]"),
        ("finetune_margin", 1.2, r"finetune margin must be a number in \(0, 1\]"),
        ("finetune_penalty", -1.0, "finetune penalty must be a number >= 0"),
        ("finetune_penalty", float("nan"), "finetune penalty must be a number >= 0"),
        ("finetune_refit", 1, "finetune refit must be True or False"),
    ],
)
def test_the_safety_fields_are_checked(field, bad, says):
    from neuroflyer.errors import NeuroflyerError

    with pytest.raises(NeuroflyerError, match=says):
        DEFAULT.replace(**{field: bad}).check()
    DEFAULT.replace(**{field: getattr(DEFAULT, field)}).check()
