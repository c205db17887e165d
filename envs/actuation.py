"""Between the policy and the fans: a delay line of whole control steps, then a first-order lag.

For every robot, control step t::

    delayed_t = action_{t - d}                   (zero before the first action arrives; d = action_delay)
    y' = (delayed_t - y) / tau                   (the delivered fraction y of the fan limits; tau = actuator_tau)

The lag is integrated exactly for a command held over the control step. Each physics step applies the mean of
y over that step, so the velocity MuJoCo's Euler step produces equals the continuous lag's at every physics
step, and y itself follows ``1 - exp(-t / tau)`` after a unit step, whatever the time step.

Default time constant: ``ASTROBEE_ACTUATOR_TAU_S``. Astrobee's force and torque come from nozzle flaps that
servos open against a fan held at a constant speed for the flight mode (its speed changes only between modes,
at most 200 RPM/s), so the servos set how fast the wrench follows a command. NASA's published propulsion model
(``nasa/astrobee``, ``gnc/pmc/src/pmc_sim.cc`` ``Blower::ServoModel``: a PID of gains 5, 1.5, 0.8 at 62.5 Hz
driving an MKS DS92A+ servo, constants in ``gnc/pmc/include/pmc/shared.h``, written to match the Simulink
``bpm_blower_propulsion_module``) opens a nozzle to 63 % of a commanded step after 0.066-0.069 s, for steps from
1/8 of the stroke to the whole stroke (two 16 ms samples of dead time, then up to 20 % overshoot). We
re-implemented that model to measure it; 0.07 s is the first-order lag with the same 63 % rise time.
"""

from __future__ import annotations

import numpy as np

ASTROBEE_ACTUATOR_TAU_S = 0.07
"""First-order equivalent of Astrobee's nozzle servo response, s (63 % rise time; source in the module doc)."""


class ActuatorLine:
    """Delay line and lag of N robots, each with its own delay and time constant.

    Args:
        num_envs: robots.
        nu: actuators per robot.
        max_delay: the longest delay any robot may get (sizes the history).
        physics_dt: MuJoCo time step, s.
    """

    def __init__(self, num_envs: int, nu: int, max_delay: int, physics_dt: float):
        self.physics_dt = physics_dt
        self.history = np.zeros((num_envs, max_delay + 1, nu))
        """(N, max_delay + 1, nu) the last actions, newest first."""
        self.delay = np.zeros(num_envs, dtype=np.int64)
        """(N,) control steps of delay."""
        self.tau = np.zeros(num_envs)
        """(N,) lag time constant, s (0: none)."""
        self.output = np.zeros((num_envs, nu))
        """(N, nu) the lag's output y at the end of the last control step."""
        self.delayed = np.zeros((num_envs, nu))
        """(N, nu) the command that acted in the last control step (the action ``delay`` steps back)."""
        self._decay = np.zeros(num_envs)
        self._mean = np.zeros(num_envs)

    @property
    def max_delay(self) -> int:
        return self.history.shape[1] - 1

    def reset(self, env_ids: np.ndarray, delay: np.ndarray, tau: np.ndarray) -> None:
        """Start robots ``env_ids`` with nothing commanded yet, with their episode's delay and time constant."""
        delay = np.asarray(delay, dtype=np.int64)
        if (delay < 0).any() or (delay > self.max_delay).any():
            raise ValueError(f"delays {delay.tolist()} outside 0..{self.max_delay}")
        self.history[env_ids] = 0.0
        self.output[env_ids] = 0.0
        self.delayed[env_ids] = 0.0
        self.delay[env_ids] = delay
        self.tau[env_ids] = tau
        tau = np.asarray(tau, dtype=np.float64)
        lagged = tau > 0.0
        safe = np.where(lagged, tau, 1.0)
        # Over one physics step a lag from y towards u ends at u + (y - u) * decay and averages
        # u + (y - u) * mean; both factors are 0 without a lag, which makes the output the command exactly.
        decay = np.where(lagged, np.exp(-self.physics_dt / safe), 0.0)
        self._decay[env_ids] = decay
        self._mean[env_ids] = np.where(lagged, safe / self.physics_dt * (1.0 - decay), 0.0)

    def controls(self, action: np.ndarray, ctrl: np.ndarray) -> None:
        """Push this step's ``action`` (N, nu) and write the per-physics-step controls into ``ctrl`` (N, K, nu)."""
        self.history[:, 1:] = self.history[:, :-1]
        self.history[:, 0] = action
        u = self.history[np.arange(len(action)), self.delay]
        self.delayed[:] = u
        y = self.output
        decay, mean = self._decay[:, None], self._mean[:, None]
        for k in range(ctrl.shape[1]):
            gap = y - u
            ctrl[:, k] = u + gap * mean
            y = u + gap * decay
        self.output[:] = y
