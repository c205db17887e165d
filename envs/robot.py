"""Astrobee's physical parameters and its MJCF model.

Sources (see ``shared/research/astrobee.md``): mass and inertia from ``nasa/astrobee``
``astrobee/config/worlds/iss.config`` (flight unit with 4 batteries, measured 2019-02-26); force limits at
the 2800 RPM impeller speed from the Brief Guide to Astrobee, Table 1; torque limits are a tenth of those,
as the guide (thrusters about 0.1 m from the centre of mass) and pyastrobee do.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

MASS_KG = 9.583788668
INERTIA_KGM2 = (0.153427995, 0.14271405, 0.162302759)
HALF_SIZE_M = 0.16
MAX_FORCE_N = (0.849, 0.406, 0.486)
MAX_TORQUE_NM = tuple(f / 10 for f in MAX_FORCE_N)
ACTION_DIM = 6
"""Actions: body-frame force (x, y, z) then torque, one site motor each."""


@dataclass(frozen=True)
class RobotConfig:
    """Physical parameters of the simulated robot (defaults: the real Astrobee)."""

    mass: float = MASS_KG
    """Mass in kg."""
    inertia: tuple[float, float, float] = INERTIA_KGM2
    """Principal moments of inertia about the centre of mass, body axes, kg m^2."""
    max_force: tuple[float, float, float] = MAX_FORCE_N
    """Largest body-frame force per axis in N (action +-1 maps onto +-this)."""
    max_torque: tuple[float, float, float] = MAX_TORQUE_NM
    """Largest body-frame torque per axis in N m."""
    physics_dt: float = 0.02
    """MuJoCo time step in s (semi-implicit Euler is accurate to < 0.1 mm over a 20 s move at 0.02 s)."""

    @property
    def gear(self) -> np.ndarray:
        return np.array([*self.max_force, *self.max_torque])


def mjcf(cfg: RobotConfig) -> str:
    """The MJCF text: a free-floating cube, zero gravity, no contacts, six body-frame wrench motors."""
    axes = np.eye(6)
    motors = "\n".join(
        f'    <motor name="{name}" site="cm" ctrlrange="-1 1" ctrllimited="true" '
        f'gear="{" ".join(f"{g:.10g}" for g in axes[i] * cfg.gear[i])}"/>'
        for i, name in enumerate(("fx", "fy", "fz", "tx", "ty", "tz"))
    )
    ixx, iyy, izz = cfg.inertia
    return f"""<mujoco model="astrobee">
  <option timestep="{cfg.physics_dt}" gravity="0 0 0" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="astrobee">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="{cfg.mass}" diaginertia="{ixx} {iyy} {izz}"/>
      <geom type="box" size="{HALF_SIZE_M} {HALF_SIZE_M} {HALF_SIZE_M}" rgba="0.85 0.85 0.8 1"/>
      <!-- A site at the centre of mass: motor gears on it act along body axes, i.e. a body-frame wrench. -->
      <site name="cm" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
{motors}
  </actuator>
</mujoco>
"""


def build_model(cfg: RobotConfig | None = None) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(mjcf(cfg or RobotConfig()))
