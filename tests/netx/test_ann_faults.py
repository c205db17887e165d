"""The ANN's faults: one float32 bit of one weight, an exponent flip's overflow commanded safely, dead neurons."""

import numpy as np
import torch

from neuroflyer.models.actor import ActorController, make_actor
from neuroflyer.netx import faults as F
from neuroflyer.netx.ann_faults import AnnFaultController


def layers_of(actor):
    return [
        (m.weight.detach().numpy(), m.bias.detach().numpy()) for m in actor if isinstance(m, torch.nn.Linear)
    ]


def test_the_ann_under_faults():
    torch.manual_seed(0)
    actor = make_actor()
    obs = np.random.default_rng(0).normal(size=(3, 12))
    clean = AnnFaultController(layers_of(actor), [1, 2, 3], [])
    clean.reset()
    assert np.allclose(clean(obs), ActorController(actor)(obs), atol=1e-6)

    flip = AnnFaultController(layers_of(actor), [1], [])
    flip.schedule_of = lambda seed: F.Schedule(F.events(1, F.WEIGHT, 1, 70, 30), 10)  # exponent's top bit
    flip.reset()
    a = flip(obs[:1])
    before, after = layers_of(actor)[1][0].reshape(-1), flip._w[0][1][0].reshape(-1)
    assert np.nonzero(before != after)[0].tolist() == [70]
    assert bin(int(before.view(np.uint32)[70] ^ after.view(np.uint32)[70])).count("1") == 1
    assert np.isfinite(a).all() and (np.abs(a) <= 1).all()

    dead = AnnFaultController(layers_of(actor), [1], [F.FaultSpec("dead", 1.0)])
    dead.reset()
    assert dead._masks[0][0].tolist() == [0.0] * 64 and np.isnan(dead._masks[0][2]).all()
    last_bias = np.clip(layers_of(actor)[2][1], -1, 1)
    assert np.allclose(
        dead(obs[:1])[0], last_bias, atol=1e-6
    ), "every hidden neuron dead: the output bias alone"
