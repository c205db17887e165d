"""Domain randomisation of mass, inertia and thrust, applied to a robot's own MjModel."""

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


def sample_dynamics(cfg: EnvConfig, rng: np.random.Generator) -> Dynamics:
    """The fixed evaluation scales, times a random draw when randomisation is on."""
    r = cfg.randomization
    mass, inertia, thrust = cfg.mass_scale, np.full(3, cfg.inertia_scale), cfg.thrust_scale
    if r.enabled:
        mass *= rng.uniform(*r.mass_range)
        inertia = inertia * rng.uniform(*r.inertia_range, size=3)
        thrust *= rng.uniform(*r.thrust_range)
    return Dynamics(float(mass), tuple(float(i) for i in inertia), float(thrust))


def apply_dynamics(
    model: mujoco.MjModel, nominal: mujoco.MjModel, dyn: Dynamics, body_id: int, scratch: mujoco.MjData
) -> None:
    """Write ``dyn`` into ``model`` (a copy of ``nominal``).

    A free leaf body is a MuJoCo "simple body" whose mass matrix is precomputed at compile time, so edits of
    ``body_mass``/``body_inertia`` only take effect after ``mj_setConst``. ``scratch`` is any MjData of the
    model's sizes; ``mj_setConst`` only uses it as workspace.
    """
    model.body_mass[body_id] = nominal.body_mass[body_id] * dyn.mass
    model.body_inertia[body_id] = nominal.body_inertia[body_id] * np.asarray(dyn.inertia)
    model.actuator_gear[:] = nominal.actuator_gear * dyn.thrust
    mujoco.mj_setConst(model, scratch)
