"""The threshold stage's closed-loop judge (``recipe.score_episodes`` > 0 and ``convert(..., rollout=...)``).

The open-loop search (``netx.fit.fit_thresholds``) judges each vThMant by the actions it changes on the check
episodes; a closed loop can react to a dead band differently (a walker's gait, a hopper's landing). So the
open-loop choice m* and every uniform rung below its largest vThMant, candidates c, each fly ``score_episodes``
episodes of the rollout (its check seeds, never trained on), and the one kept is::

    keep = argmin synops(c)   over  c : violations(c) = 0  and  score(c) >= best - slack * |best|

with synops the open-loop synaptic operations per action on the check episodes, best the highest score of a
candidate that keeps every limit, and slack ``recipe.score_slack``. Where no candidate keeps the limits, m*
stays. The rollout must give a score (a Gymnasium rollout's is the mean return). The candidates fly before the
trim stage: each with the output bias of the exported file, not the one the trim would give it.
"""

from __future__ import annotations

from dataclasses import replace

from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.fit import THRESHOLD_LADDER


def candidates(chosen: tuple[int, ...]) -> list[tuple[int, ...]]:
    """m* and every uniform rung below its largest vThMant, m* first."""
    below = [(m,) * len(chosen) for m in THRESHOLD_LADDER if m < max(chosen)]
    return [chosen, *(c for c in below if c != chosen)]


def pick(scored: list[dict], slack: float) -> int:
    """Index of the candidate kept (module docstring) among ``scored`` ({score, violations, synops} each);
    0 (m*) where none keeps the limits."""
    clean = [i for i, s in enumerate(scored) if not s["violations"]]
    if not clean:
        return 0
    best = max(scored[i]["score"] for i in clean)
    near = [i for i in clean if scored[i]["score"] >= best - slack * abs(best)]
    return min(near, key=lambda i: (scored[i]["synops"], i))


def score_thresholds(params, chosen, tried: list[dict], fly, episodes: int, slack: float):
    """The kept vThMants and the table of every candidate flown; ``params`` the file's ``ChipParams``,
    ``tried`` the open-loop check runs (each candidate's synops), ``fly`` a ``distil.Rollout``."""
    synops = {tuple(t["vth_mant"]): t["synops_per_action"] for t in tried}
    scored = []
    for c in candidates(tuple(chosen)):
        flight = fly(replace(params, vth_mant=list(c)), episodes)
        if flight.score is None:
            raise NetxError("judging thresholds by their closed loop needs a rollout that returns a score")
        scored.append(
            {"vth_mant": list(c), "score": flight.score, "violations": flight.violations, "synops": synops[c]}
        )
    kept = pick(scored, slack)
    for i, s in enumerate(scored):
        s["kept"] = i == kept
    return tuple(scored[kept]["vth_mant"]), scored
