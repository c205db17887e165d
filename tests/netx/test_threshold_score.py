"""The thresholds' closed-loop judge (``netx.threshold_score``): its candidates and its rule, and a conversion
whose thresholds a toy loop's score decides, its file holding the candidate the rule keeps."""

import numpy as np
import pytest
from toy_loop import SIZES, Flown, actor, batch_of, toy_rollout

from neuroflyer.errors import NeuroflyerError
from neuroflyer.netx.convert import convert_actor
from neuroflyer.netx.network import SIGMA_DELTA, load_network
from neuroflyer.netx.recipe import DEFAULT
from neuroflyer.netx.threshold_score import candidates, pick


def test_the_candidates_are_the_open_loop_choice_and_every_uniform_rung_below_it():
    assert candidates((6, 8)) == [(6, 8), (0, 0), (1, 1), (2, 2), (3, 3), (4, 4), (6, 6)]
    assert candidates((2, 2)) == [(2, 2), (0, 0), (1, 1)]
    assert candidates((0, 0)) == [(0, 0)]


def test_the_rule_keeps_the_sparsest_clean_candidate_near_the_best_score():
    scored = [
        {"score": 90.0, "violations": 0, "synops": 100.0},  # the open-loop choice
        {"score": 100.0, "violations": 0, "synops": 300.0},  # the best, dense
        {"score": 99.0, "violations": 0, "synops": 200.0},  # within 2 % of it, sparser
        {"score": 120.0, "violations": 3, "synops": 150.0},  # breaks a limit: never kept, not the best
    ]
    assert pick(scored, 0.02) == 2
    assert pick(scored, 0.0) == 1
    assert pick(scored, 0.5) == 0
    assert pick([dict(s, violations=1) for s in scored], 0.02) == 0


class Tracked:
    """The controller, its every action's distance to the ANN's on the same state recorded."""

    def __init__(self, controller, ann):
        self.controller, self.ann, self.errors = controller, ann, []
        self.batch = batch_of(controller)

    def reset(self):
        self.controller.reset()

    def __call__(self, x):
        a = self.controller(x)
        self.errors.append(np.abs(a - self.ann(x)).mean())
        return a


def scored_rollout(controller):
    """The toy loop, scored by how closely the SDNN's actions track the ANN's (higher better): a dead band
    costs score, so the rule has a reason to keep a denser candidate than the open-loop choice."""
    tracked = Tracked(controller, Flown(actor(), batch_of(controller)))
    seen = toy_rollout(tracked)
    return seen, -float(np.mean(tracked.errors))


@pytest.fixture(scope="module")
def judged(tmp_path_factory):
    net = actor()
    cal = toy_rollout(Flown(net, 4), seed=1)
    recipe = DEFAULT.replace(
        score_episodes=2, action_error=0.2
    )  # a loose budget: sparse open-loop thresholds
    path = tmp_path_factory.mktemp("score") / "scored.net"
    return convert_actor(net, cal, path, recipe, rollout=scored_rollout), recipe


def test_a_conversion_keeps_the_candidate_the_rule_picks_and_reports_every_one(judged):
    conv, recipe = judged
    table = conv.meta.report["check"]["thresholds_scored"]
    assert len(table) > 1 and [t["vth_mant"] for t in table] == [
        list(c) for c in candidates(tuple(table[0]["vth_mant"]))
    ]
    kept = [i for i, t in enumerate(table) if t["kept"]]
    assert kept == [pick(table, recipe.score_slack)]
    mants = [layer.vth_mant for layer in load_network(conv.path).layers if layer.neuron == SIGMA_DELTA]
    assert mants == table[kept[0]]["vth_mant"] == conv.meta.report["check"]["vth_mant"]
    assert (
        len({t["score"] for t in table}) > 1
    )  # the candidates flew differently: the score decided something


def test_score_episodes_need_a_rollout_and_automatic_thresholds(tmp_path):
    net = actor()
    cal = toy_rollout(Flown(net, 4), seed=1)
    with pytest.raises(NeuroflyerError, match="give convert a rollout"):
        convert_actor(net, cal, tmp_path / "x.net", DEFAULT.replace(score_episodes=2))
    with pytest.raises(NeuroflyerError, match="judge automatic thresholds only"):
        DEFAULT.replace(score_episodes=2, threshold=0.1).check()
    with pytest.raises(NeuroflyerError, match="score slack must be a number in"):
        DEFAULT.replace(score_slack=1.5).check()
    assert not (tmp_path / "x.net").exists() and SIZES[0] == cal.shape[-1]
