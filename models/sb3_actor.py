"""A stable-baselines3 TD3 or SAC actor, read from SB3's saved ``.zip`` without running anything from it.

``model.save("x.zip")`` writes a zip of ``data`` (JSON whose values SB3 cannot write as JSON are cloudpickled,
base64 under ``":serialized:"``), ``policy.pth`` (the policy's state dict, a torch checkpoint), the optimisers'
``*.pth`` and two text entries. ``read_sb3_actor`` trusts none of it:

1. the zip (``check_zip``): at most ``MAX_ZIP_BYTES``; every entry a plain file (no folder, link or device, no
   encryption, stored or deflated) named ``ENTRY`` (no folder part, so no path tricks), at most
   ``MAX_ENTRY_BYTES`` once inflated, names not repeated; ``data`` and ``policy.pth`` present. Nothing is
   extracted under the file's own names;
2. ``data`` is parsed as JSON (``json.loads`` evaluates nothing); no ``":serialized:"`` value is ever decoded.
   Its plain-text fields say the policy class's module (``ALGOS``: TD3's or SAC's), the activation (absent, or
   ``RELU``), no gSDE, and the Box spaces' shapes and bounds;
3. ``policy.pth`` is copied to a private temporary file and loaded by ``checkpoint_file.load_checkpoint_file``
   (its pickle's opcodes checked against an allowlist, then ``torch.load(weights_only=True)``).

The deterministic actor, from the tensors' shapes (Linear ``i`` of SB3's ``create_mlp`` at index 2 i)::

    TD3:  a = tanh(W_n relu(... relu(W_1 obs + b_1) ...) + b_n)           actor.mu.{0,2,...}
    SAC:  a = tanh(W_mu h + b_mu),  h = relu(... relu(W_1 obs + b_1))      actor.latent_pi.{0,2,...}, actor.mu

as ``nn.Sequential(Linear, ReLU, ..., Linear, Tanh)``; SAC's ``log_std``, the critics and the target networks
are not read. SB3's ``predict(obs, deterministic=True)`` then rescales ``a`` in [-1, 1] to the action space
outside the network, ``low + (a + 1) (high - low) / 2`` (``Sb3Actor.scale``); for the MuJoCo ``-v4`` tasks
(Hopper, Walker2d, HalfCheetah, Ant) the space is [-1, 1] and the rescale is the identity, which
``load_sb3_actor`` (``nf.load_actor``'s route for such a zip) requires. Observations are raw: SB3 keeps a
``VecNormalize``'s statistics in a separate pickle, which is not read. Anything else is a ``CheckpointError``
in one line.
"""

from __future__ import annotations

import json
import re
import stat
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from neuroflyer.models.checkpoint_file import load_checkpoint_file
from neuroflyer.models.checkpoint_state import CheckpointError
from neuroflyer.paths import file_sha256, not_a_file

MAX_ZIP_BYTES = 256 * 2**20
"""The largest SB3 file read (a 1024-1024 SAC with its optimisers is about 60 MB)."""
MAX_ENTRY_BYTES = 128 * 2**20
"""The largest entry once inflated."""
MAX_DATA_BYTES = 16 * 2**20
"""The largest ``data`` entry."""
MAX_WIDTH = 4096
"""The widest layer accepted."""
ENTRY = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}")
"""An entry's name: one plain name, no folder, no leading dot."""
ALGOS = {"stable_baselines3.td3.policies": "td3", "stable_baselines3.sac.policies": "sac"}
"""The policy class's module (``data``'s ``policy_class.__module__``) -> the algorithm."""
RELU = "<class 'torch.nn.modules.activation.ReLU'>"
"""How ``data`` writes ``policy_kwargs.activation_fn`` = ``nn.ReLU`` (SB3's TD3 and SAC default)."""
FLATTEN = "<class 'stable_baselines3.common.torch_layers.FlattenExtractor'>"
"""The only features extractor accepted (no parameters: the observation itself)."""
VERSION = "_stable_baselines3_version"
"""The entry holding the SB3 version that wrote the file (text)."""
BOX = re.compile(r"<class 'gym(nasium)?\.spaces\.box\.Box'>")
_NUMBER = r"[-+]?(?:(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?|inf)"
_VECTOR = re.compile(
    rf"\[\s*(?:{_NUMBER}(?:\s+{_NUMBER})*)?\s*\]|{_NUMBER}"
)  # one way to split: no backtracking blow-up
MAX_BOUNDS_TEXT = 1 << 16
"""The longest text of an action space's bounds read."""


@dataclass
class Sb3Actor:
    """A TD3 or SAC actor read from an SB3 zip."""

    actor: nn.Sequential
    """Linear, ReLU, ..., Linear, Tanh, eval mode: raw observations -> actions in [-1, 1] before ``scale``."""
    algo: str
    """``"td3"`` or ``"sac"``."""
    action_low: np.ndarray
    """The action space's lower bounds (``data``'s ``action_space.low``)."""
    action_high: np.ndarray
    """Its upper bounds."""
    path: Path
    """The zip read."""
    sha256: str
    """The zip's hash."""
    info: dict = field(default_factory=dict)
    """Sizes, activation, algorithm and SB3 version, in ``describe_actor``'s form (for ``gym_actor``'s block)."""

    @property
    def unit_box(self) -> bool:
        """Whether the action space is [-1, 1] in every dimension (``scale`` is then the identity)."""
        return bool(np.all(self.action_low == -1.0) and np.all(self.action_high == 1.0))

    def scale(self, a: np.ndarray) -> np.ndarray:
        """SB3's ``unscale_action``: the actor's ``a`` in [-1, 1] -> the action space's range."""
        return self.action_low + 0.5 * (np.asarray(a) + 1.0) * (self.action_high - self.action_low)


def is_sb3_zip(path: str | Path) -> bool:
    """Whether ``path`` is a zip holding ``policy.pth`` and ``data`` (SB3's layout), read from the zip's
    directory alone; a torch checkpoint's records sit under a folder, so it is not one."""
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
    except (OSError, zipfile.BadZipFile, ValueError):
        return False
    return {"data", "policy.pth"} <= names


def load_sb3_actor(path: str | Path) -> tuple[nn.Sequential, dict]:
    """The actor of an SB3 zip whose action space is [-1, 1] (the actor's tanh is then the action) and its
    ``info``, as ``gym_actor.load_gym_actor`` returns them; ``CheckpointError`` otherwise, naming
    ``read_sb3_actor`` for a space the actions must be rescaled to."""
    sb3 = read_sb3_actor(path)
    if not sb3.unit_box:
        raise CheckpointError(
            f"{path}: its action space is [{_shown(sb3.action_low)}, {_shown(sb3.action_high)}], not [-1, 1]; "
            "SB3 rescales the actor's tanh outside the network: read it with "
            "neuroflyer.models.sb3_actor.read_sb3_actor and apply its scale() to the actions"
        )
    return sb3.actor, {**sb3.info, "sb3_sha256": sb3.sha256}


def read_sb3_actor(path: str | Path) -> Sb3Actor:
    """The deterministic actor of the SB3 TD3 or SAC zip ``path``, read as the module docstring says."""
    path = Path(path)
    kind = not_a_file(path)
    if kind is not None:
        raise CheckpointError(f"SB3 file {path} {kind}")
    if path.stat().st_size > MAX_ZIP_BYTES:
        raise CheckpointError(f"{path} is larger than {MAX_ZIP_BYTES >> 20} MiB; not read as an SB3 actor")
    try:
        with zipfile.ZipFile(path) as zf:
            check_zip(zf, path)
            data = _read(zf, "data", MAX_DATA_BYTES, path)
            policy = _read(zf, "policy.pth", MAX_ENTRY_BYTES, path)
            names = zf.namelist()
            version = _read(zf, VERSION, 64, path) if VERSION in names else b""
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError) as exc:
        raise CheckpointError(f"{path} is not a readable SB3 zip ({type(exc).__name__}: {exc})") from exc
    meta = _metadata(data, path)
    meta["version"] = version.decode() if re.fullmatch(rb"[0-9][0-9a-z.+]{0,30}", version) else "?"
    with tempfile.TemporaryDirectory(prefix="neuroflyer-sb3-") as tmp:
        copy = Path(tmp) / "policy.pth"
        copy.write_bytes(policy)
        try:
            state = load_checkpoint_file(copy)
        except CheckpointError as exc:  # name the user's file, not the private copy
            raise CheckpointError(str(exc).replace(str(copy), f"{path} (its policy.pth)")) from None
    if not isinstance(state, dict) or not all(isinstance(k, str) for k in state):
        raise CheckpointError(f"{path}: policy.pth is not a state dict")
    actor = _build(state, meta["algo"], path)
    obs_dim, act_dim = actor[0].in_features, actor[-2].out_features
    if (obs_dim, act_dim) != (meta["obs_dim"], len(meta["low"])):
        raise CheckpointError(
            f"{path}: the actor is {obs_dim} -> {act_dim}, but its spaces say {meta['obs_dim']} -> {len(meta['low'])}"
        )
    info = {
        "activation": "relu",
        "obs_dim": obs_dim,
        "hidden_dims": [m.out_features for m in actor if isinstance(m, nn.Linear)][:-1],
        "action_dim": act_dim,
        "head": "tanh",
        "trainer": f"stable-baselines3 {meta['version']} {meta['algo'].upper()}",
    }
    return Sb3Actor(actor, meta["algo"], meta["low"], meta["high"], path, file_sha256(path), info)


def check_zip(zf: zipfile.ZipFile, path) -> None:
    """``CheckpointError`` unless every entry of ``zf`` is as the module docstring's step 1 says."""
    seen = set()
    for entry in zf.infolist():
        name = entry.filename
        mode = entry.external_attr >> 16
        what = None
        if not ENTRY.fullmatch(name):
            what = "a name with a folder, a dot first or odd characters"
        elif name in seen:
            what = "a name given twice"
        elif entry.is_dir() or stat.S_IFMT(mode) not in (0, stat.S_IFREG):  # 0: written without a type
            what = "not a plain file (a folder, link or device)"
        elif entry.flag_bits & 0x1:
            what = "encrypted"
        elif entry.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            what = "compressed other than stored or deflated"
        elif entry.file_size > MAX_ENTRY_BYTES:
            what = f"larger than {MAX_ENTRY_BYTES >> 20} MiB inflated"
        if what is not None:
            raise CheckpointError(f"{path}: entry {name[:80]!r} is {what}; not an SB3 file, refused")
        seen.add(name)
    missing = sorted({"data", "policy.pth"} - seen)
    if missing:
        raise CheckpointError(f"{path}: no {missing[0]!r} entry; not an SB3 model zip")


def _read(zf: zipfile.ZipFile, name: str, limit: int, path) -> bytes:
    # A deflated entry may inflate past the size its header claims: read one byte past the limit at most.
    with zf.open(name) as f:
        blob = f.read(limit + 1)
    if len(blob) > limit:
        raise CheckpointError(f"{path}: entry {name!r} inflates past {limit >> 20} MiB; refused")
    return blob


def _metadata(blob: bytes, path) -> dict:
    """``data``'s plain fields: the algorithm, the activation check, the spaces (no ``:serialized:`` read)."""
    try:
        data = json.loads(blob.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise CheckpointError(f"{path}: its data entry is not SB3's JSON ({type(exc).__name__})") from exc
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: its data entry is not SB3's JSON (not an object)")
    policy_class = data.get("policy_class")
    module = policy_class.get("__module__") if isinstance(policy_class, dict) else None
    if module not in ALGOS:
        raise CheckpointError(
            f"{path}: its policy is {str(module)[:80]!r}, not SB3's TD3 or SAC policy "
            f"({', '.join(ALGOS)}); only their MLP actors are read"
        )
    kwargs = data.get("policy_kwargs") or {}
    if not isinstance(kwargs, dict):
        raise CheckpointError(f"{path}: its policy_kwargs are not readable")
    activation = kwargs.get("activation_fn", RELU)
    if activation != RELU:
        raise CheckpointError(
            f"{path}: its actor's activation is {str(activation)[:80]}; the SDNN conversion needs ReLU"
        )
    extractor = kwargs.get("features_extractor_class", FLATTEN)
    if extractor != FLATTEN:
        raise CheckpointError(
            f"{path}: its features extractor is {str(extractor)[:80]}; only {FLATTEN} is read"
        )
    if data.get("use_sde") or kwargs.get("use_sde"):
        raise CheckpointError(
            f"{path}: its actor uses gSDE (use_sde=True); only the plain Gaussian/TD3 actor is read"
        )
    obs, act = (_box(data.get(name), name, path) for name in ("observation_space", "action_space"))
    low, high = _bounds(act, path)
    return {"algo": ALGOS[module], "obs_dim": obs["_shape"][0], "low": low, "high": high}


def _box(space, name, path) -> dict:
    if not isinstance(space, dict) or not BOX.fullmatch(str(space.get(":type:"))):
        raise CheckpointError(f"{path}: its {name} is not a Box")
    shape = space.get("_shape")
    if not (isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int) and shape[0] > 0):
        raise CheckpointError(f"{path}: its {name} is not a flat Box (shape {str(shape)[:40]})")
    return space


def _bounds(space: dict, path) -> tuple[np.ndarray, np.ndarray]:
    """The action space's ``low`` and ``high`` from their numpy text (``"[-1. -1. -1.]"`` or ``"-1.0"``)."""
    n = space["_shape"][0]
    out = []
    for key in ("low", "high"):
        text = space.get(key)
        if not isinstance(text, str) or len(text) > MAX_BOUNDS_TEXT or not _VECTOR.fullmatch(text.strip()):
            raise CheckpointError(f"{path}: its action space's {key} is not a list of numbers")
        values = np.array([float(v) for v in re.findall(_NUMBER, text)], dtype=np.float64)
        values = np.broadcast_to(values, (n,)).copy() if values.size == 1 else values
        if values.shape != (n,) or not np.all(np.isfinite(values)):
            raise CheckpointError(f"{path}: its action space's {key} is not {n} finite numbers")
        out.append(values)
    if not np.all(out[0] < out[1]):
        raise CheckpointError(f"{path}: its action space's low is not below its high")
    return out[0], out[1]


def _build(state: dict, algo: str, path) -> nn.Sequential:
    """Linear, ReLU, ..., Linear, Tanh from the actor's tensors (the shapes give the sizes)."""
    actor = {k[len("actor.") :]: v for k, v in state.items() if k.startswith("actor.")}
    hidden, last = ("mu", None) if algo == "td3" else ("latent_pi", "mu")
    linears = _chain(actor, hidden, path)
    if last is not None:
        linears.append(_pair(actor, last, path))
    expected = {
        f"{hidden}.{2 * i}.{p}" for i in range(len(linears) - (last is not None)) for p in ("weight", "bias")
    }
    if last is not None:
        expected |= {"mu.weight", "mu.bias", "log_std.weight", "log_std.bias"}
    odd = sorted(set(actor) - expected)
    if odd or not linears:
        what = f"holds actor.{odd[0]}" if odd else "has no actor layers"
        raise CheckpointError(
            f"{path}: its policy {what}, which SB3's {algo.upper()} MLP actor does not; refused"
        )
    layers: list[nn.Module] = []
    for i, (w, b) in enumerate(linears):
        n_out, n_in = w.shape
        if i > 0 and n_in != linears[i - 1][0].shape[0]:
            raise CheckpointError(
                f"{path}: actor layer {i} takes {n_in} inputs, but layer {i - 1} gives {linears[i - 1][0].shape[0]}"
            )
        layer = nn.Linear(n_in, n_out)
        with torch.no_grad():
            layer.weight.copy_(w)
            layer.bias.copy_(b)
        layers += [layer, nn.ReLU()]
    layers[-1] = nn.Tanh()
    return nn.Sequential(*layers).eval()


def _chain(actor: dict, prefix: str, path) -> list:
    linears = []
    while f"{prefix}.{2 * len(linears)}.weight" in actor:
        linears.append(_pair(actor, f"{prefix}.{2 * len(linears)}", path))
    return linears


def _pair(actor: dict, name: str, path) -> tuple[torch.Tensor, torch.Tensor]:
    w, b = actor.get(f"{name}.weight"), actor.get(f"{name}.bias")
    ok = (
        isinstance(w, torch.Tensor)
        and isinstance(b, torch.Tensor)
        and w.dtype == b.dtype == torch.float32
        and w.dim() == 2
        and b.shape == (w.shape[0],)
        and 0 < min(w.shape)
        and max(w.shape) <= MAX_WIDTH
    )
    if not ok:
        shapes = [tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__ for t in (w, b)]
        raise CheckpointError(
            f"{path}: actor.{name} is not a float32 Linear of at most {MAX_WIDTH} units (weight, bias: {shapes})"
        )
    if not (torch.isfinite(w).all() and torch.isfinite(b).all()):
        raise CheckpointError(f"{path}: actor.{name} holds a value that is not finite")
    return w, b


def _shown(v: np.ndarray) -> str:
    return str(float(v[0])) if np.all(v == v[0]) else np.array2string(v, precision=3)


def export_sb3_actor(zip_path: str | Path, out: str | Path, extra: dict | None = None) -> bytes:
    """Write the actor of an SB3 zip with a [-1, 1] action space as a plain-tensor actor file
    (``neuroflyer.models.gym_actor``): its ``neuroflyer`` block is ``load_sb3_actor``'s info plus ``extra``."""
    from neuroflyer.models.gym_actor import save_gym_actor

    actor, info = load_sb3_actor(zip_path)
    return save_gym_actor(actor, out, {**info, **(extra or {})})
