"""Stand-ins for a trained actor and recorded observations, for development and tests.

The prototype's trained actor had d(action)/d(obs) of 13-19 and hidden activations peaking around 10-25 on
closed-loop observations; ``scaled_random_actor`` imitates those magnitudes so the fixed-point limits bind as
they would on a real policy. Nothing here is a substitute for calibrating on a real policy's observations.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from neuroflyer.envs import ACTION_DIM, OBS_DIM
from neuroflyer.models.actor import make_actor


def random_walk_observations(
    n: int, seed: int = 0, dim: int = OBS_DIM, limit: float = 4.0, smoothness: float = 0.9
) -> np.ndarray:
    """Smooth random walks within +-limit, shape (n, dim): a velocity that is itself a damped random walk."""
    rng = np.random.default_rng(seed)
    x = np.empty((n, dim))
    pos = rng.uniform(-limit / 2, limit / 2, dim)
    vel = np.zeros(dim)
    for t in range(n):
        vel = smoothness * vel + (1 - smoothness) * rng.normal(0.0, 0.25, dim)
        pos = pos + vel
        over = np.abs(pos) > limit
        vel[over] = -vel[over]  # reflect at the walls so the walk stays in range
        pos = np.clip(pos, -limit, limit)
        x[t] = pos
    return x


def episode_observations(n_episodes: int, length: int, seed: int = 0, limit: float = 4.0) -> np.ndarray:
    """Concatenated episodes that look like closed-loop flight: a random walk within +-limit whose envelope
    decays from 1 to about 1 % (far from the goal at first, then holding near it).

    Returns shape (n_episodes * length, 12).
    """
    envelope = np.exp(-5.0 * np.arange(length) / length)[:, None] + 0.01
    return np.concatenate(
        [random_walk_observations(length, seed=seed + i, limit=limit) * envelope for i in range(n_episodes)]
    )


def scaled_random_actor(seed: int = 0, activation_peak: float = 16.0, gain: float = 15.0) -> nn.Sequential:
    """A 12-64-64-6 ReLU actor with default init, rescaled to a trained actor's magnitudes.

    Hidden layers are scaled so their activations peak near ``activation_peak`` on random-walk observations,
    and the output layer so the 95th percentile of |d action_j / d obs_i| over those observations is ``gain``
    (the prototype's 13-19 were the sensitivities of the strongest obs -> action pairs).
    """
    torch.manual_seed(seed)
    actor = make_actor()
    obs = torch.as_tensor(episode_observations(4, 500, seed=seed + 1), dtype=torch.float32)
    linears = [m for m in actor if isinstance(m, nn.Linear)]
    with torch.no_grad():
        h = obs
        for lin in linears[:-1]:
            peak = torch.relu(lin(h)).max()
            lin.weight.mul_(activation_peak / peak)
            lin.bias.mul_(activation_peak / peak)
            h = torch.relu(lin(h))
        jac = torch.autograd.functional.jacobian(lambda x: actor(x).sum(0), obs[:200])  # (6, 200, 12)
        linears[-1].weight.mul_(gain / jac.abs().quantile(0.95))
        # A trained actor holds still at the goal (obs = 0): cancel the hidden biases' offset there.
        linears[-1].bias.sub_(actor(torch.zeros(1, OBS_DIM))[0]).add_(
            torch.empty(ACTION_DIM).uniform_(-0.05, 0.05)
        )
    actor.eval()
    return actor
