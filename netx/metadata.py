"""The project's metadata inside a netx file: everything the host needs to drive the SDNN.

It lives in the HDF5 group ``neuroflyer/`` as attributes. netx only reads ``layer/``, so the file stays a
plain netx network for lava-dl, and one file is all a user needs.
"""

from __future__ import annotations

import json
from dataclasses import MISSING, dataclass, field
from pathlib import Path

import h5py
import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.sigma_delta import CHIP, CORRECTED, DEFAULT_MODEL
from neuroflyer.netx.startup_ramp import preroll_steps

GROUP = "neuroflyer"
"""HDF5 group holding the metadata; netx ignores everything outside ``layer/``."""
FORMAT_VERSION = 1
"""Bumped when a field changes meaning, so old files are refused rather than misread."""


@dataclass
class SdnnMetadata:
    """How to feed a converted actor's netx file and read its output."""

    obs_dim: int
    """Length of the observation vector (inputs of layer 0)."""
    action_dim: int
    """Length of the action vector (outputs of the last layer)."""
    input_gain: float
    """The network sees ``input_gain * obs`` (the prototype's ``c``); folded out of layer 1's weights."""
    output_scale: np.ndarray
    """Per-action factor the output layer was multiplied by; ``dequantize_action`` divides by it."""
    output_bias: np.ndarray
    """Per-action bias of the actor's last Linear, added on the host (netx's Sigma carries no bias)."""
    layer_scales: tuple[float, ...]
    """Activation scale of each hidden layer relative to the float actor (ReLU homogeneity)."""
    threshold: float
    """Hidden-layer delta threshold in float activation units, as exported (vThMant / 64)."""
    input_threshold: float
    """Input Delta layer threshold in units of ``input_gain * obs``, as exported (vThMant / 64)."""
    steps_per_control: int = 4
    """Lava steps per control step; the observation is held for all of them and the last output is used."""
    obs_limit: float = 0.0
    """The host saturates |obs| here before the input gain (``fixed_point.quantize_observation``); at most the
    input neuron's own 12-bit point ``fixed_point.saturation_point(input_gain)``, which files written before
    the host's saturation hold (0: that point)."""
    dither: float = 0.0
    """Amplitude of the host's dither (``netx.dither``), in scaled observation units; 0: none."""
    startup_ramp_steps: int = 0
    """Start-up ramp: the host feeds obs * min(1, t / R) over the first R Lava steps of an episode
    (``netx.startup_ramp``); 0 feeds the observation whole from the first step."""
    startup_preroll: bool = False
    """The ramp's steps come before the first control step (``netx.startup_ramp.preroll_steps``), whose action
    is then read after R + K Lava steps; False (every file before it): the ramp runs inside the episode."""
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

    @property
    def preroll_steps(self) -> int:
        """Lava steps fed before the first control step (``netx.startup_ramp.preroll_steps``)."""
        return preroll_steps(self.startup_ramp_steps, self.startup_preroll)


def write_metadata(h5: h5py.File, meta: SdnnMetadata) -> None:
    """Write ``meta`` into the open file's ``neuroflyer/`` group (replacing one already there)."""
    if GROUP in h5:
        del h5[GROUP]
    g = h5.create_group(GROUP)
    for name, value in vars(meta).items():
        if name == "report":
            g.attrs[name] = json.dumps(value)
        elif isinstance(value, np.ndarray | tuple | list):
            g.attrs[name] = np.asarray(value, dtype=np.float64)
        else:
            g.attrs[name] = value


def read_metadata(path: str | Path) -> SdnnMetadata | None:
    """The metadata of a netx file, or None for a netx file that has none (e.g. one lava-dl wrote).

    Raises:
        NetxError: the file is missing, is not HDF5, or has metadata of an unknown version.
    """
    with open_netx(path) as h5:
        if GROUP not in h5:
            return None
        attrs = dict(h5[GROUP].attrs)
    version = int(attrs.get("format_version", -1))
    if version != FORMAT_VERSION:
        raise NetxError(f"{path}: neuroflyer metadata version {version}, this code reads {FORMAT_VERSION}")
    kwargs = {}
    if "sigma_delta_model" not in attrs and "corrected_sigma_delta" in attrs:
        kwargs["sigma_delta_model"] = CORRECTED if bool(attrs["corrected_sigma_delta"]) else CHIP
    for name in SdnnMetadata.__dataclass_fields__:
        if name not in attrs:
            continue
        value = attrs[name]
        if name == "report":
            value = json.loads(value)
        elif name in ("output_scale", "output_bias"):
            value = np.asarray(value, dtype=np.float64)
        elif name in ("layer_scales", "hidden_thresholds"):
            value = tuple(float(v) for v in np.atleast_1d(value))
        elif isinstance(value, np.generic):
            value = value.item()
        kwargs[name] = value
    missing = [
        name
        for name, f in SdnnMetadata.__dataclass_fields__.items()
        if name not in kwargs and f.default is MISSING and f.default_factory is MISSING
    ]
    if missing:
        raise NetxError(f"{path}: neuroflyer metadata lacks {', '.join(missing)}")
    return SdnnMetadata(**kwargs)


def open_netx(path: str | Path) -> h5py.File:
    """Open a netx file read-only, turning h5py's errors into a ``NetxError`` that names the problem."""
    path = Path(path)
    if not path.is_file():
        raise NetxError(f"netx file {path} does not exist")
    if not h5py.is_hdf5(path):
        raise NetxError(f"{path} is not an HDF5 file (a netx network is HDF5)")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise NetxError(f"{path} could not be opened as HDF5: {exc}") from exc
