"""``nf.convert``'s own checks (one neuroflyer error line each) and the conversion that fits any actor: a fitted
gain and saturation, limits judged on held-out check episodes, error-budget thresholds, a tanh head."""

import warnings

import numpy as np
import pytest
import torch
from torch import nn

import neuroflyer as nf
from neuroflyer.errors import NeuroflyerError
from neuroflyer.netx.convert import ConversionWarning, convert, convert_actor
from neuroflyer.netx.metadata import read_metadata
from neuroflyer.netx.recipe import ASTROBEE, DEFAULT

SIZES = (8, 32, 32, 3)
BUDGET = 0.05
"""An error budget this random actor's 8-bit floor (p99 0.031 on its check episode) leaves room in."""


def mlp(sizes=SIZES, seed=0, head=None, relu=nn.ReLU) -> nn.Sequential:
    torch.manual_seed(seed)
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=False)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(relu())
    return nn.Sequential(*layers, *([head] if head is not None else []))


def episodes(n=4, steps=150, dim=SIZES[0], seed=1, scale=3.0) -> np.ndarray:
    """Smooth random walks with entries of order ``scale`` (not Astrobee's |obs| <= 1.1)."""
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(scale=0.15, size=(n, steps, dim)), axis=1)
    return scale * np.tanh(walk / 2)


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert isinstance(exc.value, NeuroflyerError) and "\n" not in text
    return text


def test_face_maps_convert_to_the_pipeline():
    assert nf.convert is convert and nf.ConversionRecipe() == DEFAULT


def test_no_calibration_is_one_line_not_a_torch_shape_error(tmp_path):
    with pytest.raises(NeuroflyerError) as exc:
        nf.convert(mlp(), out=tmp_path / "x.net")
    assert "calibration" in one_line(exc) and "mat1" not in str(exc.value)
    assert not (tmp_path / "x.net").exists()


@pytest.mark.parametrize("dtype", [torch.float16, torch.float64])
def test_an_actor_of_another_dtype_is_refused(tmp_path, dtype):
    with pytest.raises(NeuroflyerError) as exc:
        nf.convert(mlp().to(dtype), out=tmp_path / "x.net", calibration=episodes())
    assert f"{str(dtype).removeprefix('torch.')}; convert needs float32" in one_line(exc)


@pytest.mark.parametrize(
    "calibration, words",
    [
        (np.zeros((4, 1, 8)), "steps >= 2"),
        (np.zeros((10, 7)), "(n >= 2, 8)"),
        (np.zeros((4, 3, 8)) + 1j, "real numbers"),
        (np.full((10, 8), np.nan), "non-finite"),
        (np.array([["a"] * 8] * 3), "real numbers"),
    ],
)
def test_bad_calibration_is_one_line(tmp_path, calibration, words):
    with pytest.raises(NeuroflyerError) as exc:
        nf.convert(mlp(), out=tmp_path / "x.net", calibration=calibration)
    assert words in one_line(exc)


@pytest.mark.parametrize("recipe", ["bogus", 3, None])
def test_a_bogus_recipe_is_one_line(tmp_path, recipe):
    with pytest.raises(NeuroflyerError) as exc:
        nf.convert(mlp(), out=tmp_path / "x.net", recipe=recipe, calibration=episodes())
    assert "recipe must be a ConversionRecipe or one of 'default', 'astrobee', 'plain'" in one_line(exc)


class LeakyReLU(nn.ReLU):
    """A ReLU in name only: its forward is another function."""

    def forward(self, x):
        return torch.nn.functional.leaky_relu(x, 0.3)


class MyLinear(nn.Linear):
    def forward(self, x):
        return super().forward(x) * 2


@pytest.mark.parametrize(
    "actor", [mlp(relu=LeakyReLU), nn.Sequential(MyLinear(8, 4), nn.ReLU(), nn.Linear(4, 2))]
)
def test_a_subclass_with_another_forward_is_refused(tmp_path, actor):
    with pytest.raises(NeuroflyerError) as exc:
        nf.convert(actor, out=tmp_path / "x.net", calibration=episodes())
    assert "exactly nn.Linear and nn.ReLU" in one_line(exc)


def test_a_preset_by_name(tmp_path):
    with pytest.raises(NeuroflyerError) as exc:  # Astrobee's dither signs fit 12 inputs only
        nf.convert(mlp(), out=tmp_path / "x.net", recipe="astrobee", calibration=episodes())
    assert "12 dither signs do not fit the actor's 8 inputs" in one_line(exc)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    obs = episodes()
    path = tmp_path_factory.mktemp("fit") / "fit.net"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        nf.convert(mlp(), out=path, recipe=DEFAULT.replace(action_error=BUDGET), calibration=obs)
    return obs, path, caught


def test_the_default_fits_the_actors_own_range(fitted):
    obs, path, _ = fitted
    codec = read_metadata(path).codec
    fit_max = np.abs(obs[:3]).max()  # 4 episodes: 3 fit, 1 check
    assert codec.obs_limit == pytest.approx(DEFAULT.obs_headroom * fit_max)
    assert codec.input_gain * codec.obs_limit <= 32  # the 12-bit input at the limit
    assert not codec.clip_actions and codec.head == "" and codec.dither == 0
    assert codec.input_gain != ASTROBEE.input_gain


def test_the_report_states_the_check_episodes(fitted):
    _, path, caught = fitted
    check = read_metadata(path).report["check"]
    assert check["on"] == "check episodes" and check["episodes"] == 1 and check["steps"] == 150
    assert check["violations_total"] == 0
    assert check["added_error"]["p99"] <= BUDGET  # what the thresholds add; against the ANN it is stated
    assert check["action_error"]["p99"] > 0 and check["thresholds_tried"][0]["added_p99"] == 0
    assert 0 < check["synops_per_lava_step"] < check["synops_per_action"]
    assert {"saturated_fraction", "synops_fraction", "vth_mant", "thresholds_tried"} <= set(check)
    # the sparsest thresholds that meet the budget: one rung more on any layer misses it or was not better
    assert max(check["vth_mant"]) > 0
    assert all(issubclass(w.category, ConversionWarning) for w in caught)


def test_a_tighter_budget_gives_denser_thresholds(fitted, tmp_path):
    obs, path, _ = fitted
    loose = read_metadata(path).report["check"]
    tight = convert_actor(mlp(), obs, tmp_path / "t.net", DEFAULT.replace(action_error=0.036)).meta.report[
        "check"
    ]
    assert sum(tight["vth_mant"]) < sum(loose["vth_mant"])
    assert tight["synops_per_action"] > loose["synops_per_action"]


def test_a_violated_limit_on_the_check_episodes_is_refused_unless_allowed(tmp_path):
    obs = episodes()
    obs[-1, 70:] *= 40  # the check episode reaches far beyond the fit ones: its changes no longer fit 16 bits
    recipe = DEFAULT.replace(obs_limit=None, refits=0)
    with pytest.raises(NeuroflyerError) as exc:
        nf.convert(mlp(), out=tmp_path / "x.net", recipe=recipe, calibration=obs)
    assert "on the check episodes, values beyond 16-bit messages or 24-bit states" in one_line(exc)
    assert not (tmp_path / "x.net").exists()
    with pytest.warns(ConversionWarning, match="beyond 16-bit messages"):
        out = nf.convert(
            mlp(), out=tmp_path / "x.net", recipe=recipe.replace(allow_violations=True), calibration=obs
        )
    assert read_metadata(out).report["check"]["violations_total"] > 0


def test_a_tanh_head_is_applied_by_the_host(tmp_path):
    obs = episodes()
    actor = mlp(head=nn.Tanh())
    with torch.no_grad():
        actor[-2].weight.mul_(4.0)  # pre-tanh values beyond [-1, 1]: the head squashes them
    conv = convert_actor(actor, obs, tmp_path / "t.net", DEFAULT.replace(action_error=0.1))
    codec = conv.meta.codec
    assert codec.head == "tanh" and not codec.clip_actions
    from neuroflyer.processes.policy import SdnnPolicy

    policy = SdnnPolicy.load(tmp_path / "t.net")
    sdnn = np.stack([policy.act(o) for o in obs[-1]])
    with torch.no_grad():
        ann = actor(torch.as_tensor(obs[-1], dtype=torch.float32)).double().numpy()
    err = np.abs(sdnn - ann)  # obs[-1] is the check episode: the error is the one the report states
    p99 = np.percentile(err, 99)
    assert p99 == pytest.approx(conv.meta.report["check"]["action_error"]["p99"], rel=1e-5)  # float32 tanh
    assert np.abs(sdnn).max() <= 1 and p99 < 0.2 and err.mean() < 0.05  # unsquashed, errors would reach ~1
    assert conv.meta.report["check"]["added_error"]["p99"] <= 0.1
    assert np.abs(ann).max() > 0.8  # the pre-tanh range was wide: the head squashed it


def test_the_output_range_is_the_actors_not_minus_one_one(tmp_path):
    obs = episodes()
    actor = mlp()
    with torch.no_grad():
        actor[-1].bias.add_(5.0)  # actions near 5: a clip to [-1, 1] would lose them all
    conv = convert_actor(actor, obs, tmp_path / "r.net", DEFAULT.replace(action_error=BUDGET))
    assert (conv.meta.codec.action_low > 1).all()
    assert conv.meta.report["check"]["action_error"]["p99"] < 0.1
    clipped = convert_actor(actor, obs, tmp_path / "c.net", DEFAULT.replace(action_clip=(-1.0, 1.0)))
    assert clipped.meta.codec.clip_actions and (clipped.meta.codec.action_high == 1).all()


def test_the_printed_report_states_the_check_episodes(fitted):
    from neuroflyer.netx.conversion_report import format_report

    text = format_report(read_metadata(fitted[1]).report)
    assert "on the check episodes (1 x 150 steps): |action error| p99" in text and "per action" in text


def test_bias_correction_zeroes_the_mean_action_error_on_the_fit_episodes(tmp_path):
    from neuroflyer.netx.emulator import Emulator

    obs, actor = episodes(), mlp()
    fit = obs[:3]  # 4 episodes: 3 fit, 1 check
    with torch.no_grad():
        ann = actor(torch.as_tensor(fit, dtype=torch.float32)).double().numpy()

    def mean_error(recipe):
        conv = convert_actor(actor, obs, tmp_path / "b.net", recipe)
        emu = Emulator.from_file(conv.path, batch=len(fit))
        sdnn = np.stack([emu.act(fit[:, t]) for t in range(fit.shape[1])], axis=1)
        return (sdnn - ann).mean(axis=(0, 1)), conv.meta.codec

    recipe = DEFAULT.replace(action_error=BUDGET, threshold=0.1)  # thresholds fixed: both files alike
    plain, codec = mean_error(recipe.replace(bias_correction=False))
    corrected, corrected_codec = mean_error(recipe)
    assert np.abs(plain).max() > 1e-3  # the rounding left an offset to remove
    assert np.abs(corrected).max() < 1e-9  # the host's bias removes exactly the mean over the fit episodes
    assert np.allclose(corrected_codec.output_bias, codec.output_bias - plain)
    with pytest.raises(NeuroflyerError, match="bias correction must be True or False"):
        DEFAULT.replace(bias_correction=1).check()
