"""The finetune stage's refit (``netx.finetune.refit``) and its two-sided limit penalty: a neuron beyond the
targets is shrunk to them without changing the float network, and a sigma far below zero is penalised."""

import numpy as np
import torch

from neuroflyer.netx.finetune.chip_model import ChipParams, ChipSdnn
from neuroflyer.netx.finetune.refit import neuron_peaks, refit
from neuroflyer.netx.finetune.train import limit_penalty
from neuroflyer.netx.host import HostCodec

N_IN, N_H, N_OUT = 5, 12, 2


def model(seed=0, scale=1.0) -> ChipSdnn:
    rng = np.random.default_rng(seed)
    weights = [
        rng.uniform(-scale, scale, (N_H, N_IN)),
        rng.uniform(-scale, scale, (N_H, N_H)),
        rng.uniform(-1, 1, (N_OUT, N_H)),
    ]
    biases = [rng.uniform(-0.5, 0.5, N_H), rng.uniform(-0.5, 0.5, N_H)]
    codec = HostCodec(input_gain=4.0, output_scale=np.ones(N_OUT), output_bias=np.zeros(N_OUT))
    return ChipSdnn(ChipParams(weights, biases, [2, 2], 0, codec), learn_thresholds=False)


def inputs(seed=1, steps=200) -> torch.Tensor:
    """Input integers of two episodes whose entries jump (large per-step changes)."""
    rng = np.random.default_rng(seed)
    return torch.from_numpy(np.round(rng.uniform(-400, 400, (2, steps, N_IN))))


def float_net(m: ChipSdnn, x: np.ndarray) -> np.ndarray:
    """The unquantized latent weights as a float ReLU MLP, divided by the host's output scale."""
    h = x
    for w, b in zip(m.weights[:-1], m.biases, strict=True):
        h = np.maximum(h @ w.detach().numpy().T + b.detach().numpy(), 0.0)
    return h @ m.weights[-1].detach().numpy().T / m.output_scale.numpy()


def test_refit_brings_every_neuron_within_the_targets_and_keeps_the_float_network():
    m, x = model(scale=1.0), inputs()
    before = neuron_peaks(m, x)
    # Targets 0.6 of the largest peaks: some neurons beyond them, each shrunk by less than 2 (so the next
    # layer's grown weights stay inside the 8-bit range).
    state = 0.6 * max(float(s.max()) for s, _ in before)
    message = 0.6 * max(float(g.max()) for _, g in before)
    probe = np.random.default_rng(2).uniform(-5, 5, (50, N_IN))
    y0 = float_net(m, probe)
    codec = m.p.codec
    shrunk = refit(m, x, state, message)
    assert min(shrunk) > 0  # some neurons of each hidden layer, and an output
    assert m.p.codec is not codec and np.array_equal(codec.output_scale, np.ones(N_OUT))  # the start is kept
    np.testing.assert_array_equal(m.exported().codec.output_scale, m.output_scale.numpy())
    np.testing.assert_allclose(float_net(m, probe), y0, rtol=1e-9, atol=1e-9)
    # Measured again on the chip's 8-bit weights: within the targets up to the rounding of the shrunk weights.
    for sigma, msg in neuron_peaks(m, x):
        assert sigma.max() <= 1.1 * state and msg.max() <= 1.1 * message


def test_refit_leaves_a_network_within_its_targets_alone():
    m, x = model(scale=0.05), inputs()
    w = [p.detach().clone() for p in m.weights]
    assert refit(m, x, 30.0, 8.0) == [0, 0, 0]
    assert all(torch.equal(a, b.detach()) for a, b in zip(w, m.weights, strict=True))


def test_the_penalty_on_pre_activations_sees_a_sigma_far_below_zero():
    z = torch.zeros((1, 4, 3), dtype=torch.float64)
    sigma = z.clone()
    sigma[0, 2, 1] = -40.0  # act is relu(sigma) = 0: only the pre-activation shows the 24-bit breach
    out = {"acts": [torch.clamp(sigma, min=0.0)], "sigmas": [sigma], "msgs": [z], "y": z[..., :2]}
    assert float(limit_penalty(out, 24.0, 4.0)) == 0.0
    assert float(limit_penalty(out, 24.0, 4.0, pre_activations=True)) == 64 * 16.0**2 / 12
