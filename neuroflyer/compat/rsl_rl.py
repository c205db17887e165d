"""rsl-rl-lib 2.3.3's ``OnPolicyRunner``, and the parts of it that have no public interface.

- ``ReportingRunner.log`` / ``IterationStats``: rsl-rl offers no per-iteration callback. Its ``learn()`` calls
  ``self.log(locals())`` once an iteration's PPO update is done, after it has set ``current_learning_iteration``
  to that iteration and before the periodic save, so that is where a finished iteration can be seen. The shim
  reads the few local variables of ``learn()`` the project uses there and hands them on as ``IterationStats``.
- ``checkpoint_bytes``: rsl-rl's ``save`` builds its checkpoint dict and passes the path only to ``torch.save``,
  so a buffer in place of the path gives the exact bytes it would write, without writing them.
- ``resume``: rsl-rl's ``load`` takes only a path and reads it with ``torch.load(weights_only=False)``; the
  shim hands the runner the state the project read safely, as ``load`` would. rsl-rl 2.3.3 stores the index
  of the last *finished* iteration as ``iter`` and ``learn()`` starts at ``current_learning_iteration``, so
  continuing a run needs the ``+ 1``. It also leaves PPO's adaptive learning rate (``alg.learning_rate``) at
  its initial value; the optimiser's parameter group holds the real one.

Nothing else in the project reads ``learn()``'s local variables or relies on these details.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass

from neuroflyer.compat import require_version

WRITTEN_FOR = "2.3.3"

require_version("rsl-rl-lib", WRITTEN_FOR, "neuroflyer's rsl-rl shim")

from rsl_rl.runners import OnPolicyRunner  # noqa: E402 - only once the version is known to fit


@dataclass(frozen=True)
class IterationStats:
    """What ``learn()`` knows about the iteration it has just finished."""

    iteration: int
    """Index of the finished iteration (counting on across resumes)."""
    last_iteration: int
    """Index of the last iteration this ``learn()`` call runs."""
    collection_time: float
    """Seconds spent collecting the rollout (policy inference, environment steps, storage)."""
    learn_time: float
    """Seconds spent computing returns and in the PPO update."""
    step_logs: list[dict]
    """The environment's ``extras["log"]`` dict of each step of the rollout, in order."""
    episode_returns: list[float]
    """Returns of the last (up to 100) episodes that ended, this iteration or before."""


class ReportingRunner(OnPolicyRunner):
    """``OnPolicyRunner`` that calls ``iteration_finished(stats)`` after each iteration's update.

    rsl-rl's own ``log`` still runs (it writes the TensorBoard scalars), but its 80-column block is not printed.
    """

    def iteration_finished(self, stats: IterationStats) -> None:
        """Called once per finished iteration, before rsl-rl's periodic save of it."""

    def log(self, locs: dict, width: int = 80, pad: int = 35):
        stats = IterationStats(
            iteration=int(locs["it"]),
            last_iteration=int(locs["tot_iter"]) - 1,
            collection_time=float(locs["collection_time"]),
            learn_time=float(locs["learn_time"]),
            step_logs=list(locs["ep_infos"]),
            episode_returns=list(locs["rewbuffer"]),
        )
        self.iteration_finished(stats)
        with contextlib.redirect_stdout(io.StringIO()):
            super().log(locs, width, pad)


def checkpoint_bytes(runner: OnPolicyRunner, infos: dict) -> bytes:
    """The checkpoint ``runner.save`` would write now (policy, optimiser, ``iter``, ``infos``), as bytes."""
    buffer = io.BytesIO()
    OnPolicyRunner.save(runner, buffer, infos=infos)
    return buffer.getvalue()


def first_iteration(checkpoint: dict) -> int:
    """The index of the iteration a run continued from this (loaded) checkpoint starts with."""
    return int(checkpoint["iter"]) + 1


def resume(runner: OnPolicyRunner, checkpoint: dict) -> int:
    """Load a checkpoint, already read (as plain data, by the project), into ``runner`` to continue it;
    returns the index of the first iteration to run.

    Does what 2.3.3's ``OnPolicyRunner.load`` does for a resumed PPO run, from the dict: ``load`` would read
    the file again with ``torch.load(weights_only=False)``, which runs whatever the file's pickle calls.
    """
    if runner.alg.rnd:
        raise ValueError("resuming a run with random network distillation is not supported")
    if not runner.alg.policy.load_state_dict(checkpoint["model_state_dict"]):
        raise ValueError("the policy did not take the checkpoint's state as a resumed training")
    if runner.empirical_normalization:
        runner.obs_normalizer.load_state_dict(checkpoint["obs_norm_state_dict"])
        runner.privileged_obs_normalizer.load_state_dict(checkpoint["privileged_obs_norm_state_dict"])
    runner.alg.optimizer.load_state_dict(checkpoint["optimizer_state_dict"])
    runner.alg.learning_rate = runner.alg.optimizer.param_groups[0]["lr"]
    runner.current_learning_iteration = first_iteration(checkpoint)
    return runner.current_learning_iteration
