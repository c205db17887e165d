"""The emulator against netx in Lava (CPU, fixed_pt): equal to the last integer. A few seconds each."""

import numpy as np
import pytest
from netx_helpers import PILOTNET, needs_pilotnet

from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.lava_run import run_in_lava
from neuroflyer.netx.synthetic import episode_observations


@pytest.mark.parametrize("sigma_delta", ["chip", "corrected"])
def test_exported_actor_matches_lava_bit_for_bit(exported, sigma_delta):
    # Observations held 8 steps: long enough for the network to fall silent, so the emulator's no-op and
    # event-driven paths are exercised as well as the busy ones.
    obs = episode_observations(1, 12, seed=11)
    x, _ = exported.meta.codec.quantize(np.repeat(obs, 8, axis=0))
    lava = run_in_lava(exported.path, x, sigma_delta=sigma_delta)
    emulated = Emulator.from_file(exported.path, sigma_delta=sigma_delta).run(x)
    assert np.abs(lava.outputs).max() > 0
    np.testing.assert_array_equal(emulated, lava.outputs)


def test_corrected_and_stock_models_differ(exported):
    obs = episode_observations(1, 20, seed=11)
    x, _ = exported.meta.codec.quantize(np.repeat(obs, 4, axis=0))
    stock = Emulator.from_file(exported.path, sigma_delta="chip").run(x)
    corrected = Emulator.from_file(exported.path, sigma_delta="corrected").run(x)
    assert np.any(stock != corrected)


@needs_pilotnet
def test_pilotnet_matches_lava_bit_for_bit():
    rng = np.random.default_rng(5)
    x = np.clip(np.cumsum(rng.integers(-24, 25, (50, 2560)), axis=0), -256, 254)
    lava = run_in_lava(PILOTNET, x)
    emulated = Emulator.from_file(PILOTNET).run(x)
    assert np.abs(lava.outputs).max() > 0
    np.testing.assert_array_equal(emulated, lava.outputs)


def test_one_sigma_delta_choice_selects_the_lava_model():
    from lava.proc.sdn.process import SigmaDelta

    from neuroflyer.netx.errors import NetxError
    from neuroflyer.netx.lava_models import PySigmaDeltaModelFixedCorrected
    from neuroflyer.netx.run_config import sim_config
    from neuroflyer.netx.sigma_delta import DEFAULT_MODEL

    assert DEFAULT_MODEL == "chip"
    assert SigmaDelta not in sim_config().exception_proc_model_map  # lava 0.10.0's stock model
    assert sim_config("corrected").exception_proc_model_map[SigmaDelta] is PySigmaDeltaModelFixedCorrected
    with pytest.raises(NetxError, match="unknown SigmaDelta model 'stock'"):
        sim_config("stock")
