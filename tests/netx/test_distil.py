"""The conversion's finetune stage (``netx.finetune.distil``) on a tiny tanh-headed actor flown in a toy loop:
it lowers the check episodes' action error against the same conversion without it, keeps the unfine-tuned
file when no round does better, and its file runs in netx exactly as the emulator flies it."""

import numpy as np
import pytest
from toy_loop import RECIPE, SIZES, Flown, actor, toy_rollout

from neuroflyer.errors import NeuroflyerError
from neuroflyer.netx.convert import convert_actor
from neuroflyer.netx.finetune.distil import best_round, flights
from neuroflyer.netx.recipe import DEFAULT


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    net = actor()
    cal = toy_rollout(Flown(net, 4), seed=1)
    folder = tmp_path_factory.mktemp("distil")
    plain = convert_actor(net, cal, folder / "plain.net", RECIPE)
    tuned = convert_actor(
        net, cal, folder / "tuned.net", RECIPE.replace(finetune_rounds=2), rollout=toy_rollout
    )
    return plain, tuned


def test_finetuning_lowers_the_check_error_of_the_same_conversion(converted):
    plain, tuned = converted
    block = tuned.meta.report["finetune"]
    before = plain.meta.report["check"]["action_error"]["mean"]
    after = tuned.meta.report["check"]["action_error"]["mean"]
    assert block["history"][0]["error_mean"] == pytest.approx(before)  # round 0 is the plain conversion
    assert block["kept_round"] >= 1 and after < 0.9 * before
    assert after == pytest.approx(block["history"][block["kept_round"]]["error_mean"])
    assert tuned.meta.report["check"]["violations_total"] == 0


def test_finetuned_file_runs_in_netx_and_in_memory_as_the_emulator(converted, tmp_path):
    from neuroflyer.netx.emulator import Emulator
    from neuroflyer.netx.finetune.netx_file import chip_controller, read_params
    from neuroflyer.netx.lava_run import run_in_lava

    path = converted[1].path
    params, meta = read_params(path)
    assert meta.codec.head == "tanh" and not meta.codec.clip_actions
    emu = Emulator.from_file(path, batch=2, sigma_delta=meta.sigma_delta_model)
    mem = chip_controller(params, 2, meta.sigma_delta_model)
    mem.reset()
    obs = toy_rollout(Flown(actor(), 2), steps=20, seed=5)
    for t in range(obs.shape[1]):
        np.testing.assert_array_equal(emu.act(obs[:, t]), mem(obs[:, t]))
    x, _ = meta.codec.encode(np.repeat(obs[0], 4, axis=0), np.arange(1, 81))
    emulated = Emulator.from_file(path, sigma_delta=meta.sigma_delta_model).run(x)
    lava = run_in_lava(path, x, sigma_delta=meta.sigma_delta_model).outputs
    assert np.abs(emulated).max() > 0
    np.testing.assert_array_equal(emulated, lava)


def test_the_unfinetuned_round_is_kept_when_no_round_beats_it():
    rounds = [
        {"round": 0, "error_mean": 0.02, "violations_total": 0, "score": 100.0},
        {"round": 1, "error_mean": 0.01, "violations_total": 1, "score": 100.0},  # a limit broken
        {"round": 2, "error_mean": 0.015, "violations_total": 0, "score": 90.0},  # flies worse
        {"round": 3, "error_mean": 0.03, "violations_total": 0, "score": 120.0},  # errs more open loop
    ]
    assert best_round(rounds) == 0
    rounds[2]["score"] = 99.5  # within SCORE_SLACK of round 0's
    assert best_round(rounds) == 2
    assert best_round([{**r, "score": None} for r in rounds]) == 2
    rounds[2]["flight_violations"] = 3  # a limit broken in its own flights, not on the check episodes
    assert best_round([{**r, "flight_violations": r.get("flight_violations", 0)} for r in rounds]) == 0


def test_each_round_counts_the_limit_violations_of_its_own_flights(converted):
    history = converted[1].meta.report["finetune"]["history"]
    assert all(isinstance(h["flight_violations"], int) and h["flight_violations"] >= 0 for h in history)


@pytest.mark.parametrize(
    "answer, says",
    [
        (np.zeros((2, 5, 3)), "(steps, 6)"),
        ((np.zeros((2, 5, 6)), float("nan")), "finite"),
        ([], "no episode"),
    ],
)
def test_a_bad_rollout_answer_is_one_line(answer, says):
    class Params:
        weights = [np.zeros((SIZES[1], SIZES[0]))]

    with pytest.raises(NeuroflyerError) as exc:
        flights(answer, Params())
    assert says in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize(
    "field, bad, says",
    [
        ("finetune_rounds", -1, "finetune rounds must be an integer >= 0"),
        ("finetune_episodes", 0, "finetune episodes must be an integer >= 1"),
        ("finetune_epochs", 1.5, "finetune epochs must be an integer >= 1"),
        ("finetune_batch", True, "finetune batch must be an integer >= 1"),
        ("finetune_lr", 0.0, "finetune lr must be a positive number"),
    ],
)
def test_the_recipes_finetune_fields_are_checked(field, bad, says):
    with pytest.raises(NeuroflyerError, match=says):
        DEFAULT.replace(**{field: bad}).check()
    assert DEFAULT.finetune_rounds == 0  # off by default: it costs flights and rarely moves the return


def test_the_files_float_floor_is_the_ann_up_to_its_8bit_weights(converted):
    from neuroflyer.netx.finetune.netx_file import float_actor, read_params

    params, _ = read_params(converted[0].path)
    obs = toy_rollout(Flown(actor(), 3), seed=7).reshape(-1, SIZES[0])
    ann, floor = Flown(actor(), 0)(obs), Flown(float_actor(params), 0)(obs)
    assert 0 < np.abs(floor - ann).mean() < 0.02 and np.abs(floor).max() <= 1.0  # the tanh head kept


@pytest.mark.parametrize(
    "recipe, rollout, says",
    [
        (RECIPE, toy_rollout, "finetune_rounds and score_episodes are 0"),
        (RECIPE.replace(finetune_rounds=1), 3, "rollout must be a Gymnasium id or Env, or a callable"),
    ],
)
def test_a_rollout_is_checked_before_any_work(tmp_path, recipe, rollout, says):
    with pytest.raises(NeuroflyerError, match=says):
        convert_actor(actor(), np.zeros((2, 5, SIZES[0])), tmp_path / "x.net", recipe, rollout=rollout)
    assert not (tmp_path / "x.net").exists()
