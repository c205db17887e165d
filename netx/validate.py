"""The one check of a netx file before anything runs it: the network, the project's metadata, the environment.

Every backend (the emulator, ``lava-cpu``, ``loihi2``) and ``neuroflyer verify`` load files through here, so a
file whose metadata describes another network, or another robot, is refused with one line naming the problem
(``NetxError``, exit status 2 on the command line), before any Lava process exists.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.metadata import SdnnMetadata, check_field, open_netx, read_metadata
from neuroflyer.netx.network import DELTA, SIGMA_DELTA, NetxNetwork, load_network, require_shape
from neuroflyer.netx.sigma_delta import MODELS


def check_metadata(net: NetxNetwork, meta: SdnnMetadata, path: str | Path) -> None:
    """Raise ``NetxError`` unless ``meta`` describes ``net``.

    Checked: the sizes (metadata and network agree), the host codec (``HostCodec.check``: gain, output scale
    and bias, K, ramp, saturation, dither), thresholds, the fixed-point exponents the code is written for, and
    the SigmaDelta model's name.
    """
    where = f"{path}: neuroflyer metadata"
    for name in ("obs_dim", "action_dim"):
        check_field(name, getattr(meta, name), where)
    require_shape(net, meta.obs_dim, meta.action_dim)
    meta.codec.check(meta.obs_dim, meta.action_dim, where)
    for name in ("threshold", "input_threshold"):
        check_field(name, getattr(meta, name), where)
    if not np.isfinite(np.asarray(meta.layer_scales, dtype=np.float64)).all():
        raise NetxError(f"{where}: layer_scales are not finite: {list(meta.layer_scales)}")
    hidden = sum(layer.neuron == SIGMA_DELTA for layer in net.layers)
    if len(meta.layer_scales) != hidden:
        raise NetxError(
            f"{where}: layer_scales has {len(meta.layer_scales)} entries; the network has {hidden} hidden layers"
        )
    if meta.hidden_thresholds and len(meta.hidden_thresholds) != hidden:
        raise NetxError(
            f"{where}: hidden_thresholds has {len(meta.hidden_thresholds)} entries; the network has {hidden} "
            "hidden layers"
        )
    if (meta.spike_exp, meta.state_exp) != (fp.SPIKE_EXP, fp.STATE_EXP):
        raise NetxError(
            f"{where}: spike_exp/state_exp {meta.spike_exp}/{meta.state_exp}; this code runs "
            f"{fp.SPIKE_EXP}/{fp.STATE_EXP} (netx's)"
        )
    if meta.sigma_delta_model not in MODELS:
        raise NetxError(f"{where}: unknown sigma_delta_model {meta.sigma_delta_model!r}")


def check_environment(meta: SdnnMetadata, path: str | Path) -> None:
    """Raise ``NetxError`` unless the file's observation and action are the Astrobee environment's."""
    from neuroflyer.envs import ACTION_DIM, OBS_DIM

    for name, env_size, what in (("obs_dim", OBS_DIM, "observation"), ("action_dim", ACTION_DIM, "action")):
        value = getattr(meta, name)
        if value != env_size:
            raise NetxError(
                f"{path}: neuroflyer metadata says {name}={value}, but the environment's {what} has {env_size} "
                "entries"
            )


def read_file(path: str | Path, metadata_first: bool = False) -> tuple[NetxNetwork, SdnnMetadata | None]:
    """The network and the metadata (None where it has none) of a netx file, unchecked, read in one opening;
    ``metadata_first``: the metadata's errors take precedence over the network's."""
    with open_netx(path) as h5:
        if metadata_first:
            meta = read_metadata(path, h5=h5)
            return load_network(path, h5=h5), meta
        net = load_network(path, h5=h5)
        return net, read_metadata(path, h5=h5)


def load_any(path: str | Path) -> tuple[NetxNetwork, SdnnMetadata | None]:
    """Any netx SDNN file the emulator models: its network, and its metadata (checked) where it has some."""
    return _checked(*read_file(path), path)


def _checked(net: NetxNetwork, meta: SdnnMetadata | None, path) -> tuple[NetxNetwork, SdnnMetadata | None]:
    if meta is not None:
        check_metadata(net, meta, path)
    return net, meta


def load_converted(path: str | Path) -> tuple[NetxNetwork, SdnnMetadata]:
    """A file ``convert`` wrote, of any observation and action sizes: the network and its metadata (required).

    Raises:
        NetxError: missing, non-HDF5 or unsupported file, no neuroflyer metadata, metadata that does not fit
            the network, or a first layer that is not the Input (Delta) block.
    """
    return _converted(*load_any(path), path)


def _converted(net: NetxNetwork, meta: SdnnMetadata | None, path) -> tuple[NetxNetwork, SdnnMetadata]:
    if meta is None:
        raise NetxError(
            f"{path}: no neuroflyer metadata (input gain, output scale and bias); export the file with "
            "`neuroflyer export` or `neuroflyer.convert`"
        )
    if net.layers[0].neuron != DELTA:
        raise NetxError(f"{path}: layer 0 is not an SDNN Input (Delta) block; observations cannot be fed")
    return net, meta


def load_astrobee_sdnn(path: str | Path) -> tuple[NetxNetwork, SdnnMetadata]:
    """A converted actor's SDNN file checked for flying in the Astrobee environment: its network and metadata
    (``load_converted``, and the environment's observation and action sizes). The torch actor's checkpoint is
    ``neuroflyer.models.actor.load_actor``'s."""
    from neuroflyer.envs import ACTION_DIM, OBS_DIM

    net, meta = read_file(path, metadata_first=True)  # one opening of the file
    if meta is None:
        require_shape(net, OBS_DIM, ACTION_DIM)  # the more telling complaint, where it applies
    net, meta = _converted(*_checked(net, meta, path), path)
    check_environment(meta, path)
    return net, meta
