"""An SB3 TD3 or SAC zip gives the actor SB3 itself flies, and a hostile zip is refused with nothing run."""

import base64
import json
import os
import pickle
import stat
import zipfile

import numpy as np
import pytest
import torch
from sb3_zips import policy_state, rewrite, saved, train_zip

import neuroflyer as nf
from neuroflyer.models.checkpoint_state import CheckpointError
from neuroflyer.models.sb3_actor import MAX_ENTRY_BYTES, is_sb3_zip, read_sb3_actor

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is in the dev group")


@pytest.fixture(scope="module")
def zips(tmp_path_factory):
    d = tmp_path_factory.mktemp("sb3")
    return {
        (algo, env): train_zip(algo, env, d / f"{algo}_{env}.zip")
        for algo, env in (("TD3", "Pendulum-v1"), ("SAC", "Pendulum-v1"), ("TD3", "Hopper-v4"))
    }


def one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text and text
    return text


class Marker:
    """A pickle that, if anything unpickled it, would write ``path`` (the proof that nothing ran)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


@pytest.mark.parametrize("algo", ["TD3", "SAC"])
def test_the_actor_flies_as_sb3_predicts_deterministic_actions_scaled_to_the_space(zips, algo):
    import stable_baselines3 as sb3

    path = zips[(algo, "Pendulum-v1")]
    actor = read_sb3_actor(path)
    assert actor.algo == algo.lower() and isinstance(actor.actor[-1], torch.nn.Tanh)
    assert [m.out_features for m in actor.actor if isinstance(m, torch.nn.Linear)] == [16, 16, 1]
    assert actor.action_low.tolist() == [-2.0] and actor.action_high.tolist() == [2.0] and not actor.unit_box
    model = getattr(sb3, algo).load(path, device="cpu")
    obs = np.random.default_rng(0).uniform(-1, 1, (256, 3)).astype(np.float32) * [1, 1, 8]
    expected, _ = model.predict(obs.astype(np.float32), deterministic=True)
    with torch.no_grad():
        got = actor.scale(actor.actor(torch.as_tensor(obs, dtype=torch.float32)).numpy())
    assert np.abs(expected).max() > 0.1  # the actions are not all zero: the comparison means something
    np.testing.assert_allclose(got, expected, atol=1e-5)
    with pytest.raises(CheckpointError) as exc:  # [-2, 2]: nf.load_actor would give the unscaled tanh
        nf.load_actor(path)
    assert "not [-1, 1]" in one_line(exc) and "read_sb3_actor" in str(exc.value)


def test_nf_load_actor_and_convert_a_mujoco_actor_the_host_applies_the_tanh(zips, tmp_path):
    import stable_baselines3 as sb3

    from neuroflyer.envs.gym_env import fly_gym, stacked_observations
    from neuroflyer.models.actor import ActorController
    from neuroflyer.processes.policy import SdnnPolicy

    path = zips[("TD3", "Hopper-v4")]
    actor = nf.load_actor(path)
    episodes = stacked_observations(fly_gym(ActorController(actor), "Hopper-v4", range(1000, 1004), 60))
    obs = episodes.reshape(-1, episodes.shape[-1])
    expected, _ = sb3.TD3.load(path, device="cpu").predict(obs.astype(np.float32), deterministic=True)
    with torch.no_grad():
        ann = actor(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(ann, expected, atol=1e-5)
    net = nf.convert(actor, out=tmp_path / "hopper.net", calibration=episodes)
    policy = SdnnPolicy.load(net)
    assert policy.meta.codec.head == "tanh"
    check = episodes[-1]  # convert's check episode: the report states the error on it
    policy.reset()
    sdnn = np.stack([policy.act(o) for o in check])
    with torch.no_grad():
        x = torch.as_tensor(check, dtype=torch.float32)
        ann, pre = actor(x).double().numpy(), actor[:-1](x).double().numpy()
    err = np.abs(sdnn - ann)
    # the report's reference is float32 pre-actions through a float64 tanh; this one is torch's float32 tanh
    stated = policy.meta.report["check"]["action_error"]["p99"]
    assert np.percentile(err, 99) == pytest.approx(stated, rel=1e-5)
    assert np.abs(sdnn).max() <= 1.0 < np.abs(pre).max()  # pre-tanh values beyond 1: the head squashed them
    assert err.mean() < np.abs(sdnn - pre).mean()


def test_a_data_entry_that_would_run_code_is_never_unpickled(zips, tmp_path):
    src = zips[("TD3", "Hopper-v4")]
    marker = tmp_path / "ran"
    evil = base64.b64encode(pickle.dumps(Marker(marker))).decode()
    with zipfile.ZipFile(src) as zf:
        data = json.loads(zf.read("data"))
    for value in data.values():  # every cloudpickled value SB3 would load
        if isinstance(value, dict) and ":serialized:" in value:
            value[":serialized:"] = evil
    planted = rewrite(src, tmp_path / "planted.zip", {"data": json.dumps(data).encode()})
    assert read_sb3_actor(planted).algo == "td3"  # read from the plain fields alone
    raw = rewrite(src, tmp_path / "raw.zip", {"data": pickle.dumps(Marker(marker))})
    with pytest.raises(CheckpointError) as exc:
        read_sb3_actor(raw)
    assert "not SB3's JSON" in one_line(exc)
    assert not marker.exists()


def test_a_policy_pth_whose_pickle_calls_a_function_is_refused_before_loading(zips, tmp_path):
    marker = tmp_path / "ran"
    hostile = rewrite(zips[("TD3", "Hopper-v4")], tmp_path / "h.zip", {"policy.pth": saved(Marker(marker))})
    with pytest.raises(CheckpointError) as exc:
        nf.load_actor(hostile)
    assert (
        "system" in one_line(exc)
        and "refused" in str(exc.value)
        and f"{hostile} (its policy.pth)" in str(exc.value)
    )
    assert not marker.exists()


def link(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


@pytest.mark.parametrize(
    "entry, why",
    [
        ("../escape", "a name with a folder"),
        ("/etc/passwd", "a name with a folder"),
        ("sub/policy.pth", "a name with a folder"),
        (link("link"), "not a plain file"),
        (zipfile.ZipInfo("folder/"), "a name with a folder"),
    ],
)
def test_an_entry_with_a_path_trick_or_not_a_plain_file_is_refused(zips, tmp_path, entry, why):
    hostile = rewrite(zips[("TD3", "Hopper-v4")], tmp_path / "h.zip", add=[(entry, b"/etc/passwd")])
    with pytest.raises(CheckpointError) as exc:
        read_sb3_actor(hostile)
    assert why in one_line(exc)
    assert is_sb3_zip(hostile)  # it looks like one: refused by the reader, not by the dispatch


def test_a_symlinked_policy_and_a_repeated_name_are_refused(zips, tmp_path):
    src = zips[("TD3", "Hopper-v4")]
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(tmp_path / "l.zip", "w") as zout:
        for info in zin.infolist():
            zout.writestr(link(info.filename) if info.filename == "policy.pth" else info, zin.read(info))
    with pytest.raises(CheckpointError) as exc:
        read_sb3_actor(tmp_path / "l.zip")
    assert "policy.pth" in one_line(exc) and "not a plain file" in str(exc.value)
    with pytest.warns(UserWarning, match="Duplicate name"):
        twice = rewrite(src, tmp_path / "twice.zip", add=[("data", b"{}")])
    with pytest.raises(CheckpointError) as exc:
        read_sb3_actor(twice)
    assert "given twice" in one_line(exc)


def test_a_damaged_zip_is_one_line(zips, tmp_path):
    blob = bytearray(zips[("TD3", "Hopper-v4")].read_bytes())
    at = blob.index(b"actor.mu.0.weight") if b"actor.mu.0.weight" in blob else len(blob) // 2
    blob[at : at + 64] = bytes(64)  # inside policy.pth: its CRC no longer matches
    (tmp_path / "d.zip").write_bytes(bytes(blob))
    with pytest.raises(CheckpointError) as exc:
        read_sb3_actor(tmp_path / "d.zip")
    assert "not a readable" in one_line(exc)
    (tmp_path / "t.zip").write_bytes(bytes(blob[:100]))  # cut short: no directory
    with pytest.raises(CheckpointError) as exc:
        read_sb3_actor(tmp_path / "t.zip")
    assert "not a readable SB3 zip" in one_line(exc)


def test_a_huge_entry_is_refused_without_inflating_it(zips, tmp_path):
    huge = zipfile.ZipInfo("extra.pth")
    huge.compress_type = zipfile.ZIP_DEFLATED
    hostile = rewrite(
        zips[("TD3", "Hopper-v4")], tmp_path / "h.zip", add=[(huge, bytes(MAX_ENTRY_BYTES + 1))]
    )
    assert hostile.stat().st_size < MAX_ENTRY_BYTES // 100  # a zip bomb: small on disk
    with pytest.raises(CheckpointError) as exc:
        read_sb3_actor(hostile)
    assert "larger than" in one_line(exc)


def test_an_actor_that_is_not_a_relu_mlp_is_refused_in_one_line(tmp_path):
    tanh = train_zip("TD3", "Hopper-v4", tmp_path / "tanh.zip", activation_fn=torch.nn.Tanh)
    with pytest.raises(CheckpointError) as exc:
        nf.load_actor(tanh)
    assert "Tanh" in one_line(exc) and "needs ReLU" in str(exc.value)


def test_odd_shapes_and_extra_layers_are_refused_in_one_line(zips, tmp_path):
    src = zips[("SAC", "Pendulum-v1")]
    state = policy_state(src)
    cases = {
        "gap": ({"actor.latent_pi.2.weight": torch.zeros(16, 5)}, "takes 5 inputs"),
        "extra": ({"actor.latent_pi.3.scale": torch.ones(16)}, "holds actor.latent_pi.3.scale"),
        "int": ({"actor.mu.weight": torch.zeros(1, 16, dtype=torch.int64)}, "not a float32 Linear"),
        "nan": ({"actor.mu.bias": torch.tensor([float("nan")])}, "not finite"),
        "features": ({"actor.features_extractor.w": torch.ones(3)}, "holds actor.features_extractor.w"),
    }
    for name, (change, why) in cases.items():
        odd = rewrite(src, tmp_path / f"{name}.zip", {"policy.pth": saved({**state, **change})})
        with pytest.raises(CheckpointError) as exc:
            read_sb3_actor(odd)
        assert why in one_line(exc), name
    without = {k: v for k, v in state.items() if k != "actor.mu.weight"}
    odd = rewrite(src, tmp_path / "no_mu.zip", {"policy.pth": saved(without)})
    with pytest.raises(CheckpointError) as exc:
        read_sb3_actor(odd)
    assert "actor.mu" in one_line(exc)


def test_another_algorithm_or_a_gsde_actor_is_refused(zips, tmp_path):
    src = zips[("SAC", "Pendulum-v1")]
    with zipfile.ZipFile(src) as zf:
        data = json.loads(zf.read("data"))
    for key, value, why in (
        ("policy_class", {"__module__": "stable_baselines3.ppo.policies"}, "not SB3's TD3 or SAC"),
        ("use_sde", True, "gSDE"),
    ):
        odd = rewrite(src, tmp_path / f"{key}.zip", {"data": json.dumps({**data, key: value}).encode()})
        with pytest.raises(CheckpointError) as exc:
            read_sb3_actor(odd)
        assert why in one_line(exc)


def test_the_exported_actor_file_flies_as_the_zip(zips, tmp_path):
    from neuroflyer.models.gym_actor import load_gym_actor
    from neuroflyer.models.sb3_actor import export_sb3_actor

    path = zips[("TD3", "Hopper-v4")]
    export_sb3_actor(path, tmp_path / "a.pt", {"env": "Hopper-v4"})
    exported, info = load_gym_actor(tmp_path / "a.pt")
    assert info["head"] == "tanh" and info["env"] == "Hopper-v4" and len(info["sb3_sha256"]) == 64
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(64, 11)) * 5, dtype=torch.float32)
    with torch.no_grad():
        torch.testing.assert_close(exported(obs), nf.load_actor(path)(obs), rtol=0, atol=0)
    with pytest.raises(CheckpointError) as exc:  # [-2, 2] cannot be a plain actor file: refused, not rescaled
        export_sb3_actor(zips[("SAC", "Pendulum-v1")], tmp_path / "b.pt")
    assert "not [-1, 1]" in one_line(exc) and not (tmp_path / "b.pt").exists()


def test_eval_env_takes_an_sb3_zip(zips, tmp_path, capsys):
    from neuroflyer.apps.cli import main

    out = tmp_path / "eval"
    args = ["--seeds", "2", "--calibration-episodes", "4", "--steps", "40", "--out", str(out)]
    assert main(["eval", "--env", "Hopper-v4", "--actor", str(zips[("TD3", "Hopper-v4")]), *args]) == 0
    row = json.loads((out / "gym_eval.json").read_text())
    assert row["dense_macs"] == 11 * 16 + 16 * 16 + 16 * 3 and row["episodes"] == 2
    assert "| Hopper-v4 |" in capsys.readouterr().out
    bad = ["eval", "--env", "Walker2d-v4", "--actor", str(zips[("TD3", "Hopper-v4")]), *args, "--overwrite"]
    assert main(bad) == 2
    assert "11 -> 3, but Walker2d-v4 has 17 observations" in capsys.readouterr().err


def test_the_docs_example_runs_as_written(zips, tmp_path, monkeypatch, capsys):
    import re
    import shutil
    from pathlib import Path

    docs = Path(__file__).resolve().parents[2] / "docs" / "gymnasium.md"
    match = re.search(r"<!-- example: sb3 -->\s*```python\n(.*?)```", docs.read_text(), re.S)
    assert match, "docs/gymnasium.md lost its SB3 example"
    shutil.copy(
        zips[("TD3", "Hopper-v4")], tmp_path / "hopper_td3.zip"
    )  # the tiny TD3 stands in for a user's
    monkeypatch.chdir(tmp_path)
    exec(compile(match.group(1), str(docs), "exec"), {"__name__": "docs_example"})
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == "tanh" and re.fullmatch(r"-?\d+\.\d", printed[1]), printed
    assert (tmp_path / "hopper_td3.net").is_file()
