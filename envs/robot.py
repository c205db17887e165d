"""Astrobee's physical parameters and its MJCF model.

Sources: mass, inertia and centre-of-mass offset from ``nasa/astrobee``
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
ISS_COM_OFFSET_M = (0.003714, -0.000326, -0.002532)
"""The flight unit's centre of mass relative to its body frame (``iss.config``, ``world_inertia_com``), m."""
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


def mjcf(cfg: RobotConfig, com_offset=(0.0, 0.0, 0.0)) -> str:
    """The MJCF text: a free-floating cube, zero gravity, no contacts, six body-frame wrench motors.

    ``com_offset`` places the centre of mass away from the geometric centre (body frame, m); the motors stay
    on the site at the geometric centre, where the body frame is.
    """
    axes = np.eye(6)
    motors = "\n".join(
        f'    <motor name="{name}" site="cm" ctrlrange="-1 1" ctrllimited="true" '
        f'gear="{" ".join(f"{g:.10g}" for g in axes[i] * cfg.gear[i])}"/>'
        for i, name in enumerate(("fx", "fy", "fz", "tx", "ty", "tz"))
    )
    ixx, iyy, izz = cfg.inertia
    cx, cy, cz = com_offset
    return f"""<mujoco model="astrobee">
  <option timestep="{cfg.physics_dt}" gravity="0 0 0" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="astrobee">
      <freejoint name="root"/>
      <inertial pos="{cx:.10g} {cy:.10g} {cz:.10g}" mass="{cfg.mass}" diaginertia="{ixx} {iyy} {izz}"/>
      <geom type="box" size="{HALF_SIZE_M} {HALF_SIZE_M} {HALF_SIZE_M}" rgba="0.85 0.85 0.8 1"/>
      <!-- A site at the geometric centre: motor gears on it act along body axes, i.e. a body-frame wrench. -->
      <site name="cm" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
{motors}
  </actuator>
</mujoco>
"""


def build_model(cfg: RobotConfig | None = None, movable_com: bool = False) -> mujoco.MjModel:
    """The compiled robot, its centre of mass at the geometric centre.

    ``movable_com`` compiles it so that ``body_ipos`` may be changed afterwards (followed by ``mj_setConst``).
    With its centre of mass at the joint MuJoCo compiles the robot as a "simple body" with a diagonal mass
    matrix and keeps using that shortcut whatever ``body_ipos`` later says (the dynamics come out wrong), so the
    model is compiled with an offset, which makes the mass matrix general, and the offset is then removed.
    """
    cfg = cfg or RobotConfig()
    if not movable_com:
        return mujoco.MjModel.from_xml_string(mjcf(cfg))
    model = mujoco.MjModel.from_xml_string(mjcf(cfg, com_offset=(1e-3, 1e-3, 1e-3)))
    model.body_ipos[:] = 0.0
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model
