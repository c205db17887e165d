"""The conversion recipe: pure data (no torch on import); the CLI's base is the ``ASTROBEE`` preset, flags replace
single fields, and exporting the shipped policy with ``ASTROBEE`` reproduces the shipped network bit for bit."""

import argparse
import os
import subprocess
import sys

import numpy as np
import pytest

from neuroflyer.apps.precision_args import add_recipe_args, recipe_from_args
from neuroflyer.netx.convert import convert
from neuroflyer.netx.recipe import ASTROBEE, DEFAULT, LEVERS, PLAIN, ConversionRecipe, without_levers


def parse(*argv: str) -> ConversionRecipe:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sigma-delta", default=None)
    add_recipe_args(parser)
    return recipe_from_args(parser.parse_args(list(argv)))


def test_the_astrobee_preset_is_the_clis_and_argparse_holds_no_default():
    assert ConversionRecipe() == DEFAULT != ASTROBEE == parse()
    parser = argparse.ArgumentParser()
    add_recipe_args(parser)
    assert all(v in (None, False) for v in vars(parser.parse_args([])).values())
    assert parse("--plain") == PLAIN and without_levers(ASTROBEE) == PLAIN
    assert set(LEVERS) >= {"ramp_steps", "preroll", "output_trim", "neuron_scales", "dither"}


def test_importing_the_recipe_imports_no_torch_and_no_lava():
    code = (
        "import sys, neuroflyer as nf; r = nf.ConversionRecipe(); import neuroflyer.netx.recipe as m; "
        "r.check(); m.ASTROBEE.check(); print(sorted(k for k in sys.modules if k.split('.')[0] in "
        "('torch', 'lava', 'h5py')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize(
    "argv, changes",
    [
        (["--threshold", "0.05"], {"threshold": 0.05}),
        (["--input-threshold", "0.1"], {"input_threshold": 0.1}),
        (["--ramp-steps", "0", "--no-preroll"], {"ramp_steps": 0, "preroll": False}),
        (["--obs-limit", "none"], {"obs_limit": None, "input_gain": None}),  # a limit's gain goes with it
        (["--obs-limit", "2", "--input-gain", "8"], {"obs_limit": 2.0, "input_gain": 8.0}),
        (["--no-neuron-scales", "--greedy-scales"], {"neuron_scales": False, "search_scales": False}),
        (["--layer-thresholds", "0.05,0.1,0.2"], {"layer_thresholds": (0.05, 0.1, 0.2)}),
        (["--calibration-seeds", "20"], {"calibration_seeds": 20}),
    ],
)
def test_a_flag_replaces_its_field_and_nothing_else(argv, changes):
    assert parse(*argv) == ASTROBEE.replace(**changes)


def test_the_input_thresholds_help_says_its_default():
    parser = argparse.ArgumentParser()
    add_recipe_args(parser)
    (action,) = [a for a in parser._actions if a.dest == "input_threshold"]
    assert f"default {ASTROBEE.input_threshold}" in action.help and ASTROBEE.input_threshold == 0.0


@pytest.mark.slow
def test_the_shipped_sdnn_is_the_astrobee_preset_fine_tuned_by_finetunes_defaults(tmp_path):
    from neuroflyer.apps.calibration import calibrate
    from neuroflyer.models.actor import load_policy
    from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY
    from neuroflyer.netx.finetune.netx_file import layer_contents, layers_sha256
    from neuroflyer.netx.finetune.pipeline import finetune_file
    from neuroflyer.netx.finetune.train import FinetuneConfig
    from neuroflyer.netx.metadata import read_metadata

    policy = load_policy(DEFAULT_POLICY)
    obs = calibrate(policy.actor, ASTROBEE)
    converted = convert(policy.actor, out=tmp_path / "converted.net", recipe="astrobee", calibration=obs)
    block = read_metadata(DEFAULT_NET).report["finetune"]
    assert layers_sha256(converted) == block["source_layers_sha256"]  # the conversion, bit for bit
    finetune_file(policy.actor, converted, tmp_path / "again.net", FinetuneConfig(), progress=lambda s: None)
    again, shipped = layer_contents(tmp_path / "again.net"), layer_contents(DEFAULT_NET)
    assert len(shipped) > 20 and again.keys() == shipped.keys()
    # Fine-tuning trains in float32, whose last bits differ between CPUs, so elsewhere a weight may round the
    # other way; on the machine that made the file every integer is the same.
    for name, value in shipped.items():
        if name.endswith(("weight", "bias")):
            dtype, shape, data = value
            ours, theirs = (np.frombuffer(d, dtype=dtype).astype(np.int64) for d in (again[name][2], data))
            assert again[name][:2] == (dtype, shape)
            assert np.mean(ours == theirs) >= 0.98 and np.abs(ours - theirs).max() <= 2
        else:
            assert again[name] == shipped[name], name  # thresholds, neuron types, shapes


# ------------------------------------------------------------------ nf.convert's destination (issue 28, 2 and 4)
def _small_actor(nan: bool = False):
    import torch

    torch.manual_seed(0)
    actor = torch.nn.Sequential(torch.nn.Linear(12, 16), torch.nn.ReLU(), torch.nn.Linear(16, 6))
    if nan:
        with torch.no_grad():
            actor[2].weight[0, 0] = float("nan")
    return actor


OBS = np.random.default_rng(0).normal(size=(200, 12))


def _sha(path) -> str:
    import hashlib

    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def test_convert_never_writes_the_shipped_files(tmp_path):
    import neuroflyer as nf
    from neuroflyer.errors import NeuroflyerError

    shipped = {p: _sha(p) for p in (nf.SHIPPED_SDNN, nf.SHIPPED_POLICY)}
    link_dir = tmp_path / "policies"
    link_dir.symlink_to(nf.SHIPPED_SDNN.parent)  # the package's data reached through a link
    for out in (nf.SHIPPED_SDNN, nf.SHIPPED_POLICY, link_dir / nf.SHIPPED_SDNN.name, link_dir / "new.net"):
        for actor in (_small_actor(), _small_actor(nan=True)):  # a conversion that would work, one that fails
            with pytest.raises(NeuroflyerError, match="package's data") as refused:
                convert(actor, out=out, recipe=PLAIN, calibration=OBS)
            assert "\n" not in str(refused.value)
    assert {p: _sha(p) for p in shipped} == shipped
    assert not (nf.SHIPPED_SDNN.parent / "new.net").exists()


def test_a_failed_conversion_leaves_the_destination_as_it_was(tmp_path):
    from neuroflyer.netx.errors import NetxError

    out = convert(_small_actor(), out=tmp_path / "actor.net", recipe=PLAIN, calibration=OBS)
    before = _sha(out)
    with pytest.raises(NetxError, match="not finite") as refused:
        convert(_small_actor(nan=True), out=out, recipe=PLAIN, calibration=OBS)
    assert str(out) in str(refused.value) and ".tmp" not in str(refused.value)
    assert _sha(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["actor.net"]


def test_convert_refuses_a_link_a_folder_or_a_missing_folder_in_one_line(tmp_path):
    from neuroflyer.errors import NeuroflyerError

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    victim = elsewhere / "victim.net"
    victim.write_bytes(b"")  # an empty file: any other kind would be refused as such
    (tmp_path / "link.net").symlink_to(victim)
    (tmp_path / "dangling.net").symlink_to(elsewhere / "created.net")
    (tmp_path / "dir_link").symlink_to(elsewhere)
    os.mkfifo(tmp_path / "fifo.net")
    cases = {
        "link.net": "symbolic link",
        "dangling.net": "symbolic link",
        "fifo.net": "FIFO",
        "elsewhere": "directory",
        "missing/x.net": "does not exist",
        "victim.net/x.net": "does not exist",
    }
    for name, message in cases.items():
        with pytest.raises(NeuroflyerError, match=message) as refused:
            convert(_small_actor(), out=tmp_path / name, recipe=PLAIN, calibration=OBS)
        assert "\n" not in str(refused.value), name
    assert victim.read_bytes() == b"" and not (elsewhere / "created.net").exists()
    assert sorted(p.name for p in elsewhere.iterdir()) == ["victim.net"]
