"""Damaged copies of a netx file and of a training checkpoint, generated from the shipped ones (never stored).

``netx_cases(base)`` and ``checkpoint_cases(base)`` list ``(name, make)`` pairs; ``make(src, dst)`` writes the
damaged copy of ``src`` to ``dst``. The damage: truncations, random byte flips, every dataset, group and
attribute deleted in turn, values set to NaN, inf, huge, negative, zero, text or the wrong type, and shapes
changed consistently (a file that stays valid) or not. ``sample(cases, n, seed)`` picks a spread-out subset.
"""

from __future__ import annotations

import json
import random
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np

Make = Callable[[Path, Path], None]

ABSURD = {
    "nan": np.nan,
    "inf": np.inf,
    "-inf": -np.inf,
    "huge": 1e20,
    "big_int": 10**7,
    "neg": -1,
    "zero": 0,
    "text": "x",
    "bool": True,
    "vector": np.array([1.0, 2.0, 3.0]),
    "empty": np.zeros(0),
}
"""Values an attribute or dataset is set to."""


def _copy_then(edit: Callable[[h5py.File], None]) -> Make:
    def make(src: Path, dst: Path) -> None:
        shutil.copy(src, dst)
        with h5py.File(dst, "r+") as h5:
            edit(h5)

    return make


def _truncate(fraction: float) -> Make:
    def make(src: Path, dst: Path) -> None:
        data = src.read_bytes()
        dst.write_bytes(data[: int(len(data) * fraction)])

    return make


def _flip(n: int, seed: int) -> Make:
    def make(src: Path, dst: Path) -> None:
        data = bytearray(src.read_bytes())
        rng = random.Random(seed)
        for _ in range(n):
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
        dst.write_bytes(bytes(data))

    return make


def _set_dataset(name: str, value) -> Make:
    def edit(h5):
        if name in h5:
            del h5[name]
        h5[name] = value

    return _copy_then(edit)


def _set_attr(group: str, name: str, value) -> Make:
    def edit(h5):
        h5[group].attrs[name] = value

    return _copy_then(edit)


def _delete(name: str) -> Make:
    def edit(h5):
        del h5[name]

    return _copy_then(edit)


def _delete_attr(group: str, name: str) -> Make:
    def edit(h5):
        del h5[group].attrs[name]

    return _copy_then(edit)


def _scale_weights(name: str, factor: float) -> Make:
    def edit(h5):
        value = h5[name][()] * factor
        del h5[name]
        h5[name] = value

    return _copy_then(edit)


def _narrow_hidden(width: int, consistent: bool) -> Make:
    """Layer 1's width cut to ``width`` (its weights, bias and shape), and layer 2's inputs with it unless not
    ``consistent``."""

    def edit(h5):
        for name, cut in (("layer/1/weight", np.s_[:width]), ("layer/1/bias", np.s_[:width])):
            value = h5[name][()][cut]
            del h5[name]
            h5[name] = value
        for name, value in (("layer/1/shape", [width]), ("layer/1/outFeatures", width)):
            if name in h5:
                del h5[name]
                h5[name] = np.asarray(value, dtype=np.int64)
        if consistent:
            w2 = h5["layer/2/weight"][()][:, :width]
            del h5["layer/2/weight"]
            h5["layer/2/weight"] = w2
            del h5["layer/2/inFeatures"]
            h5["layer/2/inFeatures"] = np.int64(width)

    return _copy_then(edit)


def netx_cases(base: Path) -> list[tuple[str, Make]]:
    """Every damage of the netx file ``base`` (its layout and metadata group read from it)."""
    cases: list[tuple[str, Make]] = []
    cases += [(f"truncate_{f:g}", _truncate(f)) for f in (0.0, 0.001, 0.05, 0.2, 0.4, 0.6, 0.8, 0.95, 0.999)]
    cases += [(f"flip_{n}_bytes_{s}", _flip(n, s)) for n in (1, 4, 32, 256) for s in range(4)]
    with h5py.File(base, "r") as h5:
        nodes: list[str] = []
        h5.visit(nodes.append)
        meta = "neuroflyer"
        host = f"{meta}/host" if f"{meta}/host" in h5 else None
        meta_attrs = sorted(h5[meta].attrs) if meta in h5 else []
        host_attrs = sorted(h5[host].attrs) if host else []
    cases += [(f"delete_{n.replace('/', '.')}", _delete(n)) for n in nodes]
    cases += [(f"delete_attr_{meta}.{a}", _delete_attr(meta, a)) for a in meta_attrs]
    cases += [(f"delete_attr_host.{a}", _delete_attr(host, a)) for a in host_attrs]
    for group, names in ((meta, meta_attrs), (host, host_attrs)):
        for a in names:
            for label, value in ABSURD.items():
                cases.append((f"attr_{group.replace('/', '.')}.{a}={label}", _set_attr(group, a, value)))
    cases.append((f"attr_{meta}.report=not_json", _set_attr(meta, "report", "{not json")))
    cases.append((f"attr_{meta}.report=json_list", _set_attr(meta, "report", "[1, 2]")))
    cases.append((f"attr_{meta}.unknown", _set_attr(meta, "surprise", 1.0)))
    for layer in ("1", "2", "3"):
        for what in ("weight", "bias") if layer != "3" else ("weight",):
            name = f"layer/{layer}/{what}"
            for label, value in (("nan", np.nan), ("inf", np.inf), ("huge", 1e30), ("text", "x")):
                cases.append((f"{name.replace('/', '.')}={label}", _set_dataset(name, value)))
            cases.append((f"{name.replace('/', '.')}=fraction", _scale_weights(name, 1.37)))
            cases.append((f"{name.replace('/', '.')}=9_bits", _scale_weights(name, 300.0)))
            cases.append((f"{name.replace('/', '.')}=negated", _scale_weights(name, -1.0)))
        for what in ("neuron/vThMant", "neuron/messageBits", "shape", "type", "neuron/type"):
            name = f"layer/{layer}/{what}"
            for label, value in (
                ("nan", np.nan),
                ("neg", -5),
                ("huge", 10**12),
                ("text", "x"),
                ("frac", 2.5),
            ):
                cases.append((f"{name.replace('/', '.')}={label}", _set_dataset(name, value)))
    cases.append(("layer.0.shape=13", _set_dataset("layer/0/shape", np.array([13]))))
    cases.append(("layer.0.shape=0", _set_dataset("layer/0/shape", np.array([0]))))
    cases.append(("layer.1.inFeatures=11", _set_dataset("layer/1/inFeatures", np.int64(11))))
    cases.append(("layer.1.neuron=dataset", _set_dataset("layer/1/neuron", 1.0)))
    cases.append(("layer=dataset", _set_dataset("layer", np.arange(3))))
    cases.append(("hidden_narrowed_consistently", _narrow_hidden(48, consistent=True)))
    cases.append(("hidden_narrowed_alone", _narrow_hidden(48, consistent=False)))
    return cases


def sample(cases: list, n: int, seed: int = 0) -> list:
    """``n`` of ``cases``, spread over the kinds of damage (every k-th after a seeded shuffle of each kind)."""
    if n >= len(cases) or n <= 0:
        return list(cases) if n > 0 else []
    rng = random.Random(seed)
    order = list(cases)
    rng.shuffle(order)
    order.sort(key=lambda c: c[0].split("_")[0].split("=")[0])  # group kinds, shuffled within
    step = len(order) / n
    return [order[int(i * step)] for i in range(n)]


# ------------------------------------------------------------------------------------------------- checkpoints
def _torch_edit(edit: Callable[[dict], object]) -> Make:
    def make(src: Path, dst: Path) -> None:
        import copy

        import torch

        ckpt = copy.deepcopy(torch.load(src, map_location="cpu", weights_only=False))
        replaced = edit(ckpt)
        torch.save(ckpt if replaced is None else replaced, dst)

    return make


def _set(path: tuple, value) -> Callable[[dict], None]:
    def edit(ckpt):
        node = ckpt
        for key in path[:-1]:
            node = node[key]
        if value is _DELETE:
            del node[path[-1]]
        else:
            node[path[-1]] = value(node[path[-1]]) if callable(value) else value

    return edit


_DELETE = object()


def _config(path: tuple, value):
    return _set(("infos", "neuroflyer", "config", *path), value)


def checkpoint_cases(base: Path) -> list[tuple[str, Make]]:
    """Every damage of the checkpoint ``base`` (a ``neuroflyer train`` checkpoint with an optimiser)."""
    import torch

    nan = lambda t: torch.full_like(t, float("nan"))  # noqa: E731
    cases: list[tuple[str, Make]] = []
    cases += [(f"truncate_{f:g}", _truncate(f)) for f in (0.0, 0.01, 0.3, 0.7, 0.99)]
    cases += [(f"flip_{n}_bytes_{s}", _flip(n, s)) for n in (1, 16, 256) for s in range(2)]
    ms = "model_state_dict"
    edits = {
        "not_a_dict": lambda c: [1, 2, 3],
        "a_tensor": lambda c: torch.zeros(3),
        "model_state=str": _set((ms,), "weights"),
        "model_state=list": _set((ms,), [1, 2]),
        "model_state=empty": _set((ms,), {}),
        "model_state=missing": _set((ms,), _DELETE),
        "actor0_weight=nan": _set((ms, "actor.0.weight"), nan),
        "actor2_bias=inf": _set((ms, "actor.2.bias"), lambda t: torch.full_like(t, float("inf"))),
        "actor4_weight=int": _set((ms, "actor.4.weight"), lambda t: t.to(torch.int64)),
        "actor0_weight=str": _set((ms, "actor.0.weight"), "x"),
        "actor0_weight=13_inputs": _set((ms, "actor.0.weight"), torch.zeros(64, 13)),
        "actor4_bias=deleted": _set((ms, "actor.4.bias"), _DELETE),
        "actor_extra_layer": _set((ms, "actor.6.weight"), torch.zeros(6, 6)),
        "std=negative": _set((ms, "std"), lambda t: -t),
        "std=nan": _set((ms, "std"), nan),
        "std=deleted": _set((ms, "std"), _DELETE),
        "critic0_weight=wrong_shape": _set((ms, "critic.0.weight"), torch.zeros(128, 11)),
        "critic2_weight=nan": _set((ms, "critic.2.weight"), nan),
        "unknown_entry": _set((ms, "surprise"), torch.zeros(1)),
        "obs_norm=str": _set(("obs_norm_state_dict",), "x"),
        "obs_norm=wrong_shape": _set(
            ("obs_norm_state_dict",),
            {"_mean": torch.zeros(1, 5), "_var": torch.ones(1, 5), "_std": torch.ones(1, 5)},
        ),
        "obs_norm=nan": _set(
            ("obs_norm_state_dict",),
            {
                "_mean": torch.full((1, 12), float("nan")),
                "_var": torch.ones(1, 12),
                "_std": torch.ones(1, 12),
            },
        ),
        "obs_norm=valid": _set(
            ("obs_norm_state_dict",),
            {
                "_mean": torch.zeros(1, 12),
                "_var": torch.ones(1, 12),
                "_std": torch.ones(1, 12),
                "count": torch.tensor(5),
            },
        ),
        "optimizer=str": _set(("optimizer_state_dict",), "adam"),
        "optimizer=deleted": _set(("optimizer_state_dict",), _DELETE),
        "optimizer_lr=nan": _set(("optimizer_state_dict", "param_groups", 0, "lr"), float("nan")),
        "optimizer_lr=str": _set(("optimizer_state_dict", "param_groups", 0, "lr"), "fast"),
        "optimizer_lr=neg": _set(("optimizer_state_dict", "param_groups", 0, "lr"), -1.0),
        "optimizer_betas=str": _set(("optimizer_state_dict", "param_groups", 0, "betas"), "b"),
        "optimizer_groups=str": _set(("optimizer_state_dict", "param_groups"), "g"),
        "optimizer_state=list": _set(("optimizer_state_dict", "state"), [1]),
        "optimizer_exp_avg=wrong_shape": _set(
            ("optimizer_state_dict", "state", 1, "exp_avg"), torch.zeros(3)
        ),
        "optimizer_exp_avg=nan": _set(("optimizer_state_dict", "state", 1, "exp_avg"), nan),
        "iter=str": _set(("iter",), "many"),
        "iter=neg": _set(("iter",), -5),
        "iter=huge": _set(("iter",), 10**20),
        "iter=nan": _set(("iter",), float("nan")),
        "infos=str": _set(("infos",), "x"),
        "neuroflyer_block=str": _set(("infos", "neuroflyer"), "x"),
        "activation=elu": _set(("infos", "neuroflyer", "activation"), "elu"),
        "activation=number": _set(("infos", "neuroflyer", "activation"), 5),
        "config=str": _set(("infos", "neuroflyer", "config"), "cfg"),
        "config_num_envs=huge": _config(("num_envs",), 10**9),
        "config_seed=str": _config(("seed",), "one"),
        "config_seed=huge": _config(("seed",), 10**11),
        "config_lr=nan": _config(("algorithm", "learning_rate"), float("nan")),
        "config_gamma=str": _config(("algorithm", "gamma"), "high"),
        "config_critic=narrow": _config(("policy", "critic_hidden_dims"), [64]),
        "config_episode_length=str": _config(("env", "episode_length"), "long"),
        "config_window=float": _config(("curriculum", "window"), 0.5),
        "config_policy=list": _config(("policy",), [1]),
        "curriculum=str": _set(("infos", "neuroflyer", "curriculum"), "half"),
    }
    cases += [(name, _torch_edit(edit)) for name, edit in edits.items()]
    return cases


def v2_copy(src: Path, dst: Path) -> Path:
    """``src`` with its metadata rewritten in the current layout (``neuroflyer/host`` subgroup)."""
    from neuroflyer.netx.metadata import read_metadata, write_metadata

    meta = read_metadata(src)
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as h5:
        write_metadata(h5, meta)
    return dst


def outcome_ok(rc: int, output: str) -> str | None:
    """None when a command's ending is acceptable (exit 0, or exit 2 with one line of error and no
    traceback), else why not."""
    if "Traceback" in output:
        return f"traceback (exit {rc})"
    if rc == 0:
        return None
    if rc != 2:
        return f"exit {rc}"
    errors = [line for line in output.strip().splitlines() if line.startswith("neuroflyer")]
    return None if len(errors) == 1 else f"exit 2 with {len(errors)} error lines"


def json_line(**fields) -> str:
    return json.dumps(fields, sort_keys=True)


# ----------------------------------------------------------------------------------------- hostile files
class _Payload:
    """Pickled as a call of ``func(*args)``: what a hostile checkpoint runs when it is unpickled."""

    def __init__(self, func, *args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _marker_calls(marker: Path) -> dict:
    import builtins
    import os

    code = f"open({str(marker)!r}, 'w').write('ran')"
    return {
        "os.system": _Payload(os.system, f"echo ran > {marker}"),
        "builtins.exec": _Payload(builtins.exec, code),
        "builtins.eval": _Payload(builtins.eval, code),
        "Path.write_text": _Payload(Path.write_text, marker, "ran"),  # pickled through builtins.getattr
    }


def _saved(obj, dst: Path, **kwargs) -> None:
    import torch

    torch.save(obj, dst, **kwargs)


def _swap_pickle(dst: Path, data_pkl: bytes) -> None:
    """Rewrite the zip checkpoint ``dst`` with its ``data.pkl`` replaced by ``data_pkl`` (same layout)."""
    import zipfile

    with zipfile.ZipFile(dst) as z:
        members = [(i, z.read(i.filename)) for i in z.infolist()]
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as z:
        for info, data in members:
            z.writestr(info, data_pkl if info.filename.endswith("/data.pkl") else data)


def hostile_checkpoint_cases(marker: Path) -> list[tuple[str, Make]]:
    """Checkpoints whose loading would write ``marker`` (or run other code) if anything in them ran.

    Payloads alone and riding in a copy of the shipped checkpoint (which passes every structure check
    after loading), in torch's zip format, torch's legacy format, a protocol-4 pickle (``STACK_GLOBAL``) and
    a TorchScript archive (which ``torch.load`` hands to ``torch.jit.load``)."""
    import pickle

    import torch

    calls = _marker_calls(marker)
    cases: list[tuple[str, Make]] = []
    for name, payload in calls.items():
        cases.append((f"pickle_{name}", lambda src, dst, p=payload: _saved({"model_state_dict": p}, dst)))

        def riding(src, dst, p=payload):
            ckpt = torch.load(src, map_location="cpu", weights_only=True)
            ckpt["infos"]["neuroflyer"]["note"] = p
            _saved(ckpt, dst)

        cases.append((f"shipped_plus_{name}", riding))
    payload = calls["builtins.exec"]
    cases.append(
        (
            "legacy_format_exec",
            lambda src, dst: _saved({"model_state_dict": payload}, dst, _use_new_zipfile_serialization=False),
        )
    )

    def protocol4(src, dst):
        _saved({"model_state_dict": {}}, dst)
        _swap_pickle(dst, pickle.dumps({"model_state_dict": payload}, protocol=4))

    cases.append(("stack_global_exec", protocol4))

    def raw_pickle(src, dst):
        dst.write_bytes(pickle.dumps({"model_state_dict": payload}, protocol=2))

    cases.append(("bare_pickle_exec", raw_pickle))

    def torchscript(src, dst):
        torch.jit.save(torch.jit.script(torch.nn.Linear(12, 6)), str(dst))

    cases.append(("torchscript_archive", torchscript))

    def extra_record(src, dst):
        import zipfile

        shutil.copy(src, dst)
        with zipfile.ZipFile(dst, "a") as z:
            prefix = z.namelist()[0].split("/")[0]
            z.writestr(f"{prefix}/constants.pkl", pickle.dumps(payload, protocol=2))

    cases.append(("shipped_plus_constants_pkl", extra_record))
    return cases


def hostile_netx_cases(outside: Path) -> list[tuple[str, Make]]:
    """netx files that take data from outside themselves (``outside``, a folder for the other files): an
    external link, external storage, a virtual dataset, a soft link, a plugin filter."""

    def other(dst: Path, src: Path) -> Path:
        path = outside / f"{dst.stem}.other.net"
        shutil.copy(src, path)
        return path

    def weight(src: Path) -> np.ndarray:
        with h5py.File(src, "r") as h5:
            return h5["layer/1/weight"][()]

    def external_link(src, dst):
        target = other(dst, src)

        def edit(h5):
            del h5["layer/1/weight"]
            h5["layer/1/weight"] = h5py.ExternalLink(str(target), "layer/1/weight")

        _copy_then(edit)(src, dst)

    def external_group(src, dst):
        target = other(dst, src)

        def edit(h5):
            del h5["layer/2"]
            h5["layer/2"] = h5py.ExternalLink(str(target), "layer/2")

        _copy_then(edit)(src, dst)

    def external_storage(src, dst):
        w = weight(src)
        raw = outside / f"{dst.stem}.raw"
        w.tofile(raw)

        def edit(h5):
            del h5["layer/1/weight"]
            h5.create_dataset(
                "layer/1/weight", shape=w.shape, dtype=w.dtype, external=[(str(raw), 0, w.nbytes)]
            )

        _copy_then(edit)(src, dst)

    def virtual(src, dst):
        target, w = other(dst, src), weight(src)

        def edit(h5):
            del h5["layer/1/weight"]
            layout = h5py.VirtualLayout(shape=w.shape, dtype=w.dtype)
            layout[:] = h5py.VirtualSource(str(target), "layer/1/weight", shape=w.shape)
            h5.create_virtual_dataset("layer/1/weight", layout)

        _copy_then(edit)(src, dst)

    def soft(src, dst):
        def edit(h5):
            h5["layer/1/weight_data"] = h5["layer/1/weight"][()]
            del h5["layer/1/weight"]
            h5["layer/1/weight"] = h5py.SoftLink("/layer/1/weight_data")

        _copy_then(edit)(src, dst)

    def plugin_filter(src, dst):
        w = weight(src)

        def edit(h5):
            del h5["layer/1/weight"]
            h5.create_dataset(
                "layer/1/weight", data=w, chunks=w.shape, compression="lzf"
            )  # h5py's own plugin

        _copy_then(edit)(src, dst)

    return [
        ("external_link", external_link),
        ("external_link_group", external_group),
        ("external_storage", external_storage),
        ("virtual_dataset", virtual),
        ("soft_link", soft),
        ("plugin_filter", plugin_filter),
    ]


PLANTS = ("link", "dangling", "fifo")
"""What is planted at a name a run writes in its folder: a symbolic link to a file outside the folder, a link
to a name outside that does not exist yet, a FIFO."""


VICTIM_TEXT = "IMPORTANT USER DATA\n"
VICTIM_JSON = '{"note": "IMPORTANT USER DATA"}\n'


def plant(path: Path, kind: str, outside: Path) -> Path:
    """Plant ``kind`` (one of ``PLANTS``, or ``dir_link``: a link to a folder outside) at ``path``; returns
    the outside file or folder it points to (``outside/<name>.<kind>.victim``: for ``link`` a file of the kind
    the name holds, JSON or text; for ``dangling`` missing)."""
    import os

    victim = outside / f"{path.name}.{kind}.victim"
    if kind == "link":  # of the kind the name holds, so that only the link itself can be the reason to refuse
        victim.write_text(VICTIM_JSON if path.suffix in (".json", ".jsonl") else VICTIM_TEXT)
        path.symlink_to(victim)
    elif kind == "dangling":
        path.symlink_to(victim)
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "dir_link":
        victim.mkdir()
        (victim / "keep.txt").write_text("IMPORTANT USER DATA\n")
        path.symlink_to(victim, target_is_directory=True)
    else:
        raise ValueError(kind)
    return victim


def tree_digests(folder: Path) -> dict[str, str]:
    """sha256 of every regular file under ``folder`` (links not followed), and the names of the rest."""
    import hashlib
    import os
    import stat

    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = Path(root) / name
            mode = os.lstat(p).st_mode
            key = str(p.relative_to(folder))
            out[key] = (
                hashlib.sha256(p.read_bytes()).hexdigest() if stat.S_ISREG(mode) else stat.filemode(mode)
            )
    return out


class Hung(Exception):
    """A call ran past its ``deadline``."""


def deadline(seconds: int):
    """A context manager raising ``Hung`` in the main thread if its block runs past ``seconds`` (SIGALRM): an
    open of a FIFO that waits for a writer fails the test instead of hanging it."""
    import contextlib
    import signal

    @contextlib.contextmanager
    def bound():
        def ring(signum, frame):
            raise Hung(f"still running after {seconds} s")

        old = signal.signal(signal.SIGALRM, ring)
        signal.alarm(seconds)
        try:
            yield
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)

    return bound()
