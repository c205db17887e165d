"""A tiny tanh-headed actor and the toy loop it is flown in, for the finetune stage's tests."""

import numpy as np
import torch
from torch import nn

from neuroflyer.netx.recipe import DEFAULT

SIZES = (6, 24, 24, 2)
RECIPE = DEFAULT.replace(
    threshold=0.5,
    state_target=30.0,
    message_target=6.0,
    finetune_episodes=2,
    finetune_epochs=6,
    finetune_lr=3e-4,
    layer_bias_correction=False,
)
"""A fixed coarse threshold (no search: seconds; its dead band leaves an error to fine-tune away), scales near
the limits, two toy flights per round; the hidden biases as rounded (corrected, this toy's round 2 errs 28 % less
than round 0 but flies nearer the limits than ``check_margin``, so round 0 is kept and the stage is not seen)."""


def actor() -> nn.Sequential:
    torch.manual_seed(3)
    a, b, c = (nn.Linear(i, o) for i, o in zip(SIZES[:-1], SIZES[1:], strict=True))
    with torch.no_grad():
        a.weight.mul_(2.0)
    return nn.Sequential(a, nn.ReLU(), b, nn.ReLU(), c, nn.Tanh())


def batch_of(controller) -> int:
    return controller.batch if hasattr(controller, "batch") else controller.emulator.batch


def toy_rollout(controller, steps=60, seed=0):
    """A damped linear system the controller steers: x' = 0.9 x + 0.5 B a + noise (same noise every call)."""
    rng = np.random.default_rng(seed)
    n = batch_of(controller)
    mix = rng.normal(size=(SIZES[-1], SIZES[0]))
    x = rng.normal(scale=1.5, size=(n, SIZES[0]))
    controller.reset()
    seen = []
    for _ in range(steps):
        seen.append(x.copy())
        x = 0.9 * x + 0.5 * controller(x) @ mix + rng.normal(scale=0.3, size=x.shape)
    return np.stack(seen, axis=1)


class Flown:
    """The ANN flown in the toy loop, for calibration."""

    def __init__(self, module, n):
        self.module, self.batch = module, n

    def reset(self):
        pass

    def __call__(self, x):
        with torch.no_grad():
            return self.module(torch.as_tensor(x, dtype=torch.float32)).double().numpy()
