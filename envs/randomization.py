"""Domain randomisation of mass, inertia, thrust and centre of mass, applied to a robot's own MjModel."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from neuroflyer.envs.config import EnvConfig


@dataclass(frozen=True)
class Dynamics:
    """Multipliers on the nominal robot for one episode."""

    mass: float = 1.0
    """Mass multiplier."""
    inertia: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Per-axis inertia multipliers."""
    thrust: float = 1.0
    """Force and torque limit multiplier."""
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Centre of mass relative to the geometric centre, body frame, m."""


def sample_dynamics(cfg: EnvConfig, rng: np.random.Generator) -> Dynamics:
    """The fixed evaluation scales and offset, with a random draw on top when randomisation is on.

    The centre of mass is drawn only when its range is non-zero, so that configurations without it consume the
    random stream exactly as before it existed.
    """
    r = cfg.randomization
    mass, inertia, thrust = cfg.mass_scale, np.full(3, cfg.inertia_scale), cfg.thrust_scale
    com = np.asarray(cfg.com_offset, dtype=np.float64)
    if r.enabled:
        mass *= rng.uniform(*r.mass_range)
        inertia = inertia * rng.uniform(*r.inertia_range, size=3)
        thrust *= rng.uniform(*r.thrust_range)
        if r.com_offset > 0:
            com = com + rng.uniform(-r.com_offset, r.com_offset, size=3)
    return Dynamics(
        float(mass), tuple(float(i) for i in inertia), float(thrust), tuple(float(c) for c in com)
    )


def movable_com(cfg: EnvConfig) -> bool:
    """Whether any robot of ``cfg`` may get a centre of mass away from the geometric centre."""
    return any(c != 0 for c in cfg.com_offset) or (
        cfg.randomization.enabled and cfg.randomization.com_offset > 0
    )


def apply_dynamics(
    model: mujoco.MjModel, nominal: mujoco.MjModel, dyn: Dynamics, body_id: int, scratch: mujoco.MjData
) -> None:
    """Write ``dyn`` into ``model`` (a copy of ``nominal``).

    A free leaf body is a MuJoCo "simple body" whose mass matrix is precomputed at compile time, so edits of
    ``body_mass``/``body_inertia`` only take effect after ``mj_setConst``. ``scratch`` is any MjData of the
    model's sizes; ``mj_setConst`` only uses it as workspace. A centre-of-mass offset needs a model built with
    ``build_model(movable_com=True)`` (see there why).
    """
    if any(dyn.com_offset) and model.body_simple[body_id]:
        raise ValueError("a centre-of-mass offset needs a model built with build_model(movable_com=True)")
    model.body_ipos[body_id] = dyn.com_offset
    model.body_mass[body_id] = nominal.body_mass[body_id] * dyn.mass
    model.body_inertia[body_id] = nominal.body_inertia[body_id] * np.asarray(dyn.inertia)
    model.actuator_gear[:] = nominal.actuator_gear * dyn.thrust
    mujoco.mj_setConst(model, scratch)
