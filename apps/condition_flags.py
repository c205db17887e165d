"""Flight-condition flags shared by ``fly``, ``eval`` and ``train``, and the SDNN's ``--steps-per-control``.

``add_condition_args(parser)`` adds the flags; ``conditions_from_args(args)`` checks them and returns the
``EnvConfig`` fields they set (flags left out are left out, so the environment's defaults, the ideal robot,
stay). Bad values raise ``ConditionError`` naming the flag; the CLI prints it on one line and exits with 2.
"""

from __future__ import annotations

import argparse
import math

from neuroflyer.envs.actuation import ASTROBEE_ACTUATOR_TAU_S
from neuroflyer.envs.config import EnvConfig
from neuroflyer.envs.robot import ISS_COM_OFFSET_M
from neuroflyer.errors import NeuroflyerError
from neuroflyer.processes.backends import SDNN_BACKENDS

SCALE_FLAGS = ("mass_scale", "inertia_scale", "thrust_scale")
PIPELINE_DEPTH = 3
"""Lava steps from the SDNN's input to its output: one per Dense layer of the 12-64-64-6 actor."""


class ConditionError(NeuroflyerError, ValueError):
    """A flight-condition flag that cannot be flown; the message names the flag and what it takes."""


def add_condition_args(parser: argparse.ArgumentParser) -> None:
    """The condition flags, the mass, inertia and thrust scales included."""
    g = parser.add_argument_group("flight conditions (default: the ideal robot)")
    g.add_argument(
        "--action-delay",
        default=None,
        metavar="N",
        help="control steps between an observation and its action",
    )
    g.add_argument(
        "--obs-noise",
        default=None,
        metavar="POS_M,ATT_DEG[,VEL,RATE]",
        help="sensor noise SDs on position (m) and attitude (deg); velocity (m/s) and rate (rad/s) default to "
        "0.4/s times those",
    )
    g.add_argument(
        "--actuator-tau",
        nargs="?",
        const=str(ASTROBEE_ACTUATOR_TAU_S),
        default=None,
        metavar="S",
        help=f"first-order lag of force and torque, s (alone: Astrobee's nozzle servos, {ASTROBEE_ACTUATOR_TAU_S})",
    )
    g.add_argument(
        "--com-offset",
        default=None,
        metavar="X,Y,Z|iss",
        help="centre of mass from the geometric centre, body frame, m (iss: the flight unit's, "
        f"{', '.join(f'{1e3 * c:.1f}' for c in ISS_COM_OFFSET_M)} mm); write --com-offset=-X,Y,Z when X < 0",
    )
    g.add_argument(
        "--init-velocity",
        default=None,
        metavar="LIN,ANG",
        help="largest initial speed per axis, m/s and rad/s",
    )
    g.add_argument("--mass-scale", type=float, default=None, help="multiply the robot's mass")
    g.add_argument("--inertia-scale", type=float, default=None, help="multiply its principal inertias")
    g.add_argument("--thrust-scale", type=float, default=None, help="multiply its force and torque limits")


def conditions_from_args(args: argparse.Namespace, episode_length: int | None = None) -> dict:
    """The ``EnvConfig`` overrides the flags ask for (only those given), checked.

    Args:
        args: parsed flags of ``add_condition_args`` (scale flags are read where the parser has them).
        episode_length: control steps of the episodes flown (default ``EnvConfig().episode_length``), which a
            delay must be shorter than.

    Raises:
        ConditionError: a negative or non-numeric value, a malformed vector, or a delay not shorter than the
            episode.
    """
    out: dict = {}
    length = episode_length or EnvConfig().episode_length
    if getattr(args, "action_delay", None) is not None:
        delay = _whole(args.action_delay, "--action-delay")
        if delay >= length:
            raise ConditionError(
                f"--action-delay {delay} is not shorter than the episode ({length} control steps): no action "
                "would act within it"
            )
        out["action_delay"] = delay
    if getattr(args, "obs_noise", None) is not None:
        values = _vector(args.obs_noise, "--obs-noise", (2, 4), "POS_M,ATT_DEG[,VEL_M_S,RATE_RAD_S]")
        out["obs_noise_position"], out["obs_noise_attitude_deg"] = values[:2]
        if len(values) == 4:
            out["obs_noise_lin_vel"], out["obs_noise_ang_vel"] = values[2:]
    if getattr(args, "actuator_tau", None) is not None:
        out["actuator_tau"] = _vector(args.actuator_tau, "--actuator-tau", (1,), "S")[0]
    if getattr(args, "com_offset", None) is not None:
        if args.com_offset.strip().lower() == "iss":
            com = list(ISS_COM_OFFSET_M)
        else:
            com = _vector(args.com_offset, "--com-offset", (3,), "X,Y,Z", signed=True)
        out["com_offset"] = com  # a list, as JSON gives it back (EnvConfig stores a tuple)
    if getattr(args, "init_velocity", None) is not None:
        out["init_lin_vel"], out["init_ang_vel"] = _vector(
            args.init_velocity, "--init-velocity", (2,), "LIN,ANG"
        )
    for name in SCALE_FLAGS:
        value = getattr(args, name, None)
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                raise ConditionError(
                    f"--{name.replace('_', '-')} must be a finite number above 0, not {value}"
                )
            out[name] = float(value)
    return out


def _whole(text: str, flag: str) -> int:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ConditionError(f"{flag} takes a whole number of control steps, not {text!r}") from None
    if not math.isfinite(value) or value != int(value) or value < 0:
        raise ConditionError(f"{flag} takes a whole number of control steps >= 0, not {text!r}")
    return int(value)


def _vector(text: str, flag: str, sizes: tuple[int, ...], form: str, signed: bool = False) -> list[float]:
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = None
    counts = " or ".join(str(n) for n in sizes)
    if values is None or len(values) not in sizes or not all(math.isfinite(v) for v in values):
        raise ConditionError(f"{flag} takes {form} ({counts} comma-separated numbers), not {text!r}")
    if not signed and any(v < 0 for v in values):
        raise ConditionError(f"{flag} takes numbers >= 0 ({form}), not {text!r}")
    return values


# ---------------------------------------------------------------------------------------------------- SDNN timing
def add_steps_per_control_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--steps-per-control",
        type=int,
        default=None,
        metavar="K",
        help="SDNN backends: Lava steps per control step (default: the netx file's, 4); 1 is the pipelined mode",
    )


def pipeline_delay(steps_per_control: int, depth: int = PIPELINE_DEPTH) -> int:
    """Control steps between the observation an SDNN action is computed from and the control step it is read in.

    The observation of control step c is held over Lava steps cK + 1 ... cK + K and the action is read at the
    last of them; the output there reflects the input ``depth`` Lava steps earlier.
    """
    from neuroflyer.netx.host import ControlClock

    return ControlClock(int(steps_per_control)).delay(depth)


PREFLIGHT_SEEDS = tuple(range(100000, 100100))
"""Held-out goals (never used in training) the pipelined check flies, with the undock."""
PREFLIGHT_SUCCESS = 0.99
"""Least success the pipelined check accepts."""


def check_steps_per_control(
    steps_per_control: int | None,
    backends,
    net=None,
    conditions: dict | None = None,
    seeds=PREFLIGHT_SEEDS,
) -> int | None:
    """``steps_per_control`` if every backend can fly it, else ``ConditionError`` saying why.

    K below the network's depth pipelines the layers, so each action comes from an older observation (K = 1:
    three control steps). Whether a policy holds its goals that late depends on the policy, so a pipelined K
    is first flown in the bit-exact emulator (what Lava and Loihi 2 compute) over the held-out random goals and
    the undock, under ``conditions``; below 99 % success it is refused with what it reached.

    Args:
        steps_per_control: K, or None (the netx file's).
        backends: the backends asked for (K applies to the SDNN ones only).
        net: the netx file (None: the shipped one).
        conditions: ``EnvConfig`` overrides of the flight (``conditions_from_args``).
        seeds: the random goals of the check.
    """
    if steps_per_control is None:
        return None
    k = steps_per_control
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ConditionError(f"--steps-per-control takes a whole number of Lava steps >= 1, not {k!r}")
    others = [b for b in backends if b not in SDNN_BACKENDS]
    if others:
        raise ConditionError(
            f"--steps-per-control applies to the SDNN backends ({', '.join(SDNN_BACKENDS)}), not {', '.join(others)}"
        )
    lag = pipeline_delay(k)
    if lag == 0:
        return k
    success = pipelined_success(k, net, conditions or {}, seeds)
    if success < PREFLIGHT_SUCCESS:
        extra = (conditions or {}).get("action_delay", 0)
        raise ConditionError(
            f"--steps-per-control {k} pipelines the SDNN's {PIPELINE_DEPTH} Dense layers (each delays by one Lava "
            f"step), so every action is computed from an observation {lag} control step(s) old"
            + (f" ({lag + extra} with --action-delay {extra})" if extra else "")
            + f"; flown so in the emulator (bit-exact with Lava), this network reaches the goal in "
            f"{100 * success:.1f} % of the undock and {len(seeds)} held-out random goals (at least "
            f"{100 * PREFLIGHT_SUCCESS:.0f} % needed). Fly K >= {PIPELINE_DEPTH + 1}, the netx file's default"
        )
    return k


def pipelined_success(k: int, net, conditions: dict, seeds) -> float:
    """Success rate of the SDNN at K over the undock and the random goals ``seeds``, in the emulator."""
    from neuroflyer.envs import eval_env_config, fly
    from neuroflyer.models.shipped import DEFAULT_NET
    from neuroflyer.netx.emulator_controller import EmulatorController

    episodes = []
    for task, task_seeds in (("undock", list(seeds)[:1]), ("random", list(seeds))):
        cfg = eval_env_config(task, **conditions)
        episodes += fly(EmulatorController.from_file(net or DEFAULT_NET, len(task_seeds), k), cfg, task_seeds)
    return sum(e.success for e in episodes) / len(episodes)
