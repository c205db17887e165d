"""The project's metadata inside a netx file: everything the host needs to drive the SDNN.

It lives in the HDF5 group ``neuroflyer/`` as attributes, with the host's settings in its subgroup ``host``
(``netx.host.HostCodec``). netx only reads ``layer/``, so the file stays a plain netx network for lava-dl, and
one file is all a user needs. A reader refuses what it does not know (another version, an unknown attribute)
rather than fly a file without part of its settings.
"""

from __future__ import annotations

import json
from contextlib import contextmanager, nullcontext
from dataclasses import MISSING, dataclass, field
from pathlib import Path

import h5py
import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.attrs import Bound, as_bool, as_floats, as_int, as_json, as_str, scalar, shown
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.self_contained import check_self_contained
from neuroflyer.netx.sigma_delta import CHIP, CORRECTED, DEFAULT_MODEL
from neuroflyer.paths import not_a_file

GROUP = "neuroflyer"
"""HDF5 group holding the metadata; netx ignores everything outside ``layer/``."""
HOST = "host"
"""Subgroup of ``GROUP`` holding the ``HostCodec``."""
FORMAT_VERSION = 2
"""Bumped when a field changes meaning or place; version 1 (flat host attributes) is read by ``_from_v1``."""


@dataclass
class SdnnMetadata:
    """How to feed a converted actor's netx file and read its output."""

    obs_dim: int
    """Length of the observation vector (inputs of layer 0)."""
    action_dim: int
    """Length of the action vector (outputs of the last layer)."""
    layer_scales: tuple[float, ...]
    """Activation scale of each hidden layer relative to the float actor (ReLU homogeneity)."""
    threshold: float
    """Hidden-layer delta threshold in float activation units, as exported (vThMant / 64)."""
    input_threshold: float
    """Input Delta layer threshold in units of ``input_gain * obs``, as exported (vThMant / 64)."""
    codec: HostCodec
    """The host's settings: gain, saturation, dither, ramp and pre-roll, K, output scale and bias."""
    hidden_thresholds: tuple[float, ...] = ()
    """Each hidden layer's delta threshold as exported (vThMant / 64); empty in files written before
    per-layer thresholds, where ``threshold`` applies to every hidden layer."""
    chip_unverified: str = ""
    """Comma-separated features of this file that no chip is known to run (e.g. ``cum_error``); empty when
    everything in it is known to run on Loihi 2."""
    spike_exp: int = fp.SPIKE_EXP
    """Exponent of graded spikes above the state units (netx ``spike_exp``)."""
    state_exp: int = fp.STATE_EXP
    """Exponent of neuron state (netx's hard-coded ``state_exp``)."""
    sigma_delta_model: str = DEFAULT_MODEL
    """SigmaDelta model the scales were searched and the report measured with (``netx.sigma_delta``).

    Files written before the choice existed carry ``corrected_sigma_delta`` instead; it is read as
    ``corrected`` (True) or ``chip`` (False)."""
    source_sha256: str = ""
    """sha256 of the checkpoint the network was converted from."""
    source_path: str = ""
    """Where that checkpoint was read from (informational)."""
    report: dict = field(default_factory=dict)
    """The conversion report (see ``neuroflyer.netx.conversion_report``) as plain JSON data."""
    format_version: int = FORMAT_VERSION
    """Version of this layout."""


def write_metadata(h5: h5py.File, meta: SdnnMetadata) -> None:
    """Write ``meta`` into the open file's ``neuroflyer/`` group (replacing one already there)."""
    if GROUP in h5:
        del h5[GROUP]
    g = h5.create_group(GROUP)
    for name, value in vars(meta).items():
        if name == "codec":
            g.create_group(HOST).attrs.update(value.to_attrs())
        elif name == "report":
            g.attrs[name] = json.dumps(value)
        elif isinstance(value, np.ndarray | tuple | list):
            g.attrs[name] = np.asarray(value, dtype=np.float64)
        else:
            g.attrs[name] = value


def read_metadata(path: str | Path, *, h5: h5py.File | None = None) -> SdnnMetadata | None:
    """The metadata of a netx file, or None for a netx file that has none (e.g. one lava-dl wrote); ``h5``: the
    file already open (``open_netx``; None: opened here).

    Raises:
        NetxError: the file is missing or is not HDF5, or its metadata has a version, an attribute or a
            subgroup this code does not know, or lacks a field (one line naming the file and the field).
    """
    with open_netx(path) if h5 is None else nullcontext(h5) as h5:
        if GROUP not in h5:
            return None
        attrs = dict(h5[GROUP].attrs)
        groups = {name: dict(h5[GROUP][name].attrs) for name in h5[GROUP]}
    version = scalar(attrs.pop("format_version", -1))
    if type(version) is int and version == 1 and not groups:
        return _from_v1(attrs, path)
    if type(version) is not int or version != FORMAT_VERSION:
        raise NetxError(
            f"{path}: neuroflyer metadata format_version {shown(version)}, this code reads {FORMAT_VERSION}"
        )
    unknown = sorted(set(groups) - {HOST})
    if unknown or HOST not in groups:
        what = f"unknown subgroup {unknown[0]!r}" if unknown else f"no {HOST!r} subgroup"
        raise NetxError(f"{path}: neuroflyer metadata has {what}")
    return _metadata(attrs, HostCodec.from_attrs(groups[HOST], f"{path}: neuroflyer/{HOST}"), path)


V1_HOST = {
    "input_gain": "input_gain",
    "output_scale": "output_scale",
    "output_bias": "output_bias",
    "obs_limit": "obs_limit",
    "dither": "dither",
    "startup_ramp_steps": "ramp_steps",
    "startup_preroll": "preroll",
    "steps_per_control": "steps_per_control",
}
"""Version 1's flat host attributes and the ``HostCodec`` field each became."""


def _from_v1(attrs: dict, path: str | Path) -> SdnnMetadata:
    """A version-1 file: its flat host attributes become the codec. Its dither was Astrobee's layout
    (``netx.dither.DITHER_SIGNS``), the only one version 1 knew."""
    from neuroflyer.netx.dither import DITHER_SIGNS

    where = f"{path}: neuroflyer metadata"
    host = {new: attrs.pop(old) for old, new in V1_HOST.items() if old in attrs}
    if "corrected_sigma_delta" in attrs and "sigma_delta_model" not in attrs:
        corrected = as_bool(attrs.pop("corrected_sigma_delta"), where, "corrected_sigma_delta")
        attrs["sigma_delta_model"] = CORRECTED if corrected else CHIP
    obs_dim = as_int(attrs.get("obs_dim", 0), where, "obs_dim", 0, SIZE_MAX)
    host["dither_signs"] = DITHER_SIGNS if obs_dim == len(DITHER_SIGNS) else np.zeros(0)
    host["schema_version"] = 1
    return _metadata(attrs, HostCodec.from_attrs(host, where), path)


def _metadata(attrs: dict, codec: HostCodec, path: str | Path) -> SdnnMetadata:
    fields = SdnnMetadata.__dataclass_fields__
    unknown = sorted(set(attrs) - set(fields))
    if unknown:
        raise NetxError(
            f"{path}: unknown neuroflyer metadata attribute {unknown[0]!r} (written by newer code?)"
        )
    where = f"{path}: neuroflyer metadata"
    kwargs = {"codec": codec}
    for name, value in attrs.items():
        kwargs[name] = _typed(name, value, where)
    missing = [
        name
        for name, f in fields.items()
        if name not in kwargs and f.default is MISSING and f.default_factory is MISSING
    ]
    if missing:
        raise NetxError(f"{path}: neuroflyer metadata lacks {missing[0]!r}")
    return SdnnMetadata(**kwargs)


SIZE_MAX = 1 << 16
"""The most observation or action entries a file may declare."""
THRESHOLD_MAX = fp.VTH_MANT_MAX / 64
"""The largest threshold: its vThMant (threshold x 64) must fit the 24-bit state."""
_TEXT = ("chip_unverified", "sigma_delta_model", "source_sha256", "source_path")


BOUNDS = {
    "threshold": Bound(float, 0.0, THRESHOLD_MAX),
    "input_threshold": Bound(float, 0.0, THRESHOLD_MAX),
    "obs_dim": Bound(int, 1, SIZE_MAX),
    "action_dim": Bound(int, 1, SIZE_MAX),
}
"""The metadata's scalar fields with bounds of their own (the host's are ``netx.host.BOUNDS``); the reader
(``read_metadata``) and the check (``netx.validate.check_metadata``) read them through it. The other integers
(the exponents, ``format_version``) are int32."""
_INT32 = Bound(int, -(2**31), 2**31 - 1)


def check_field(name: str, value, where: str):
    """``value`` as the numeric field ``name``'s kind within ``BOUNDS``, or ``NetxError`` naming the field."""
    return BOUNDS.get(name, _INT32).read(value, where, name)


def _typed(name: str, value, where: str):
    """The attribute ``name``'s value as its field's type, within the bounds the file format allows."""
    if name == "report":
        return as_json(value, where, name)
    if name in _TEXT:
        return as_str(value, where, name)
    if name == "layer_scales":
        return tuple(as_floats(value, where, name, low=np.finfo(float).tiny).tolist())
    if name == "hidden_thresholds":
        return tuple(as_floats(value, where, name, 0.0, THRESHOLD_MAX).tolist())
    return check_field(name, value, where)


@contextmanager
def open_netx(path: str | Path):
    """Open a netx file read-only; h5py's errors, on opening and on every read inside the block, become a
    ``NetxError`` that names the file and the problem (a damaged container raises many unrelated types)."""
    path = Path(path)
    kind = not_a_file(path)
    if kind is not None:
        raise NetxError(f"netx file {path} {kind}")
    try:
        is_hdf5 = h5py.is_hdf5(path)
    except OSError as exc:
        raise NetxError(f"{path} could not be read: {_first_line(exc)}") from exc
    if not is_hdf5:
        raise NetxError(f"{path} is not an HDF5 file (a netx network is HDF5)")
    try:
        h5 = h5py.File(path, "r")
    except (OSError, RuntimeError, ValueError) as exc:
        raise NetxError(f"{path} could not be opened as HDF5: {_first_line(exc)}") from exc
    try:
        with h5:
            check_self_contained(h5, path)  # nothing read from another file
            yield h5
    except NetxError:
        raise
    except DAMAGE as exc:
        raise NetxError(f"{path}: damaged HDF5 container ({type(exc).__name__}: {_first_line(exc)})") from exc


DAMAGE = (OSError, RuntimeError, KeyError, ValueError, TypeError, IndexError, OverflowError, AttributeError)
"""What h5py and numpy raise reading a damaged file (a bad heap, a truncated dataset, an unknown type)."""


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [""])[0][:200]
