"""``SdnnPolicy.act``'s fast paths (the codec's plan, the in-place host encoder, the layered float32 synapses,
the limit screen) against the reference path written plainly in the same run: ``HostCodec.encode`` and
``fixed_point.delta_encode`` at every Lava step into one batch-1 emulator per robot. Actions, limit counts and
activity bit for bit, on flight-like and on random saturating observations, at batch 1 and at a batch that takes
the large-batch paths."""

import numpy as np
import pytest

from neuroflyer.models.shipped import DEFAULT_NET
from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.synthetic import episode_observations
from neuroflyer.netx.validate import load_astrobee_sdnn
from neuroflyer.processes.policy import SdnnPolicy


def reference_episode(obs: np.ndarray, sigma_delta: str):
    """One robot's actions (T, 6), limit violations and activity totals, computed plainly."""
    net, meta = load_astrobee_sdnn(DEFAULT_NET)
    codec, vth = meta.codec, int(net.layers[0].vth)
    emu = Emulator(net.without_input(), sigma_delta=sigma_delta, meta=meta)
    act = residue = np.zeros((1, 12), np.int32)
    t, actions = 0, []
    for c, o in enumerate(obs):
        for _ in range(codec.clock.steps_of_control(c == 0)):
            t += 1
            q, _ = codec.encode(o[None], t)
            message, act, residue, _ = fp.delta_encode(q, act, residue, vth, codec.message_bits)
            y = emu.step(message)
        actions.append(codec.decode(y)[0])
    return np.array(actions), emu.limit_violations(), np.stack(emu.activity_totals())


@pytest.mark.parametrize("sigma_delta", ["chip", "corrected"])
@pytest.mark.parametrize("batch", [1, 72])
def test_act_equals_the_plain_reference(batch, sigma_delta):
    rng = np.random.default_rng(batch)
    steps = 24
    walk = episode_observations(1, 3 * steps, seed=batch).reshape(3 * steps, 1, 12)
    obs = walk[(np.arange(steps)[:, None] + 3 * np.arange(batch)) % len(walk), 0]  # (T, B, 12)
    bursts = (
        rng.random((steps, batch, 1)) < 0.15
    )  # some robots' observations jump far: 16-bit messages saturate
    obs = np.where(bursts, rng.normal(scale=3.0, size=obs.shape), obs)
    policy = SdnnPolicy.load(sigma_delta=sigma_delta)
    got = np.array([policy.act(o[0] if batch == 1 else o) for o in obs]).reshape(steps, batch, 6)
    counts = policy.episode_counts()
    totals = 0
    violations = 0
    for b in range(batch):
        want, limits, activity = reference_episode(obs[:, b], sigma_delta)
        np.testing.assert_array_equal(got[:, b], want)
        assert counts[b]["limit_violations"] == limits.robot(0)["limit_violations"]
        assert counts[b]["limit_violations_by_layer"] == limits.robot(0)["limit_violations_by_layer"]
        totals += activity
        violations += counts[b]["limit_violations"]
    np.testing.assert_array_equal(np.stack(policy._controller.emulator.activity_totals()), totals)
    assert policy._controller.messages_saturated > 0 and violations > 0, "the slow paths must be exercised"
