"""``SdnnPolicy``: a converted actor's netx file as a policy to call from a notebook, or to wire into Lava.

::

    policy = SdnnPolicy.load(path)       # checked as every backend checks it (netx.validate.load_actor)
    policy.reset()                       # a fresh episode: network state zero, the host's Lava-step clock at 0
    a = policy.act(obs)                  # one control step: encode, K Lava steps, decode (the emulator)
    chain = policy.lava_processes()      # Quantize -> netx Network -> Dequantize, connected, for a Lava graph

``act`` is the bit-exact emulator (``neuroflyer.netx.emulator``), so its actions equal those of the Lava
processes fed the same observations at the same Lava steps (the host codec's timing, ``netx.host``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import NetxNetwork
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL, check_model
from neuroflyer.netx.validate import check_environment, load_converted
from neuroflyer.processes.closed_loop import SdnnChain, connect_sdnn


class SdnnPolicy:
    """A netx SDNN with the project's host codec: observations in, actions in [-1, 1] out.

    Args:
        path: the netx file (``load`` checks it first).
        net: its network (``netx.network.load_network``).
        meta: its metadata, host codec included.
        sigma_delta: the SigmaDelta arithmetic of ``act``: ``chip`` (lava 0.10.0's stock model, the default) or
            ``corrected`` (``netx.sigma_delta``).
    """

    def __init__(self, path: Path, net: NetxNetwork, meta: SdnnMetadata, sigma_delta: str = DEFAULT_MODEL):
        self.path, self.net, self.meta = Path(path), net, meta
        self.sigma_delta = check_model(sigma_delta)
        self._emulator: Emulator | None = None
        self._stepped = False

    @classmethod
    def load(cls, path: str | Path | None = None, sigma_delta: str = DEFAULT_MODEL) -> SdnnPolicy:
        """The policy of a netx file written by ``convert``, of any sizes (None: the shipped Astrobee SDNN).

        Raises:
            NetxError: the file is missing, damaged, or not a converted actor, in one line naming the field.
        """
        from neuroflyer.models.shipped import DEFAULT_NET

        path = Path(path) if path is not None else DEFAULT_NET
        net, meta = load_converted(path)
        return cls(path, net, meta, sigma_delta)

    @property
    def codec(self) -> HostCodec:
        """The host's side: input gain, saturation, dither, start-up ramp, K, output scale and bias."""
        return self.meta.codec

    @property
    def obs_dim(self) -> int:
        return self.meta.obs_dim

    @property
    def action_dim(self) -> int:
        return self.meta.action_dim

    def check_environment(self) -> None:
        """Raise ``NetxError`` unless the file's sizes are the Astrobee environment's (before ``fly``)."""
        check_environment(self.meta, self.path)

    def reset(self) -> None:
        """Start a fresh episode: the network's state as a freshly started Lava network's, the clock at 0."""
        if self._emulator is not None:
            self._emulator.reset()
        self._stepped = False

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One control step for one robot, (obs_dim,) -> (action_dim,), or for B at once, (B, obs_dim) ->
        (B, action_dim). State carries over between calls until ``reset``; B is fixed within an episode."""
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if batch.ndim != 2 or batch.shape[1] != self.obs_dim:
            raise NetxError(
                f"{self.path}: act takes ({self.obs_dim},) or (B, {self.obs_dim}), got {obs.shape}"
            )
        emulator = self._emulator_for(len(batch))
        action = emulator.act(batch)
        self._stepped = True
        return action[0] if single else action

    __call__ = act
    """A policy is a controller (``neuroflyer.envs.controller``): ``fly`` calls it with (N, obs_dim)."""

    def episode_counts(self) -> list[dict]:
        """Per robot since ``reset``: the SigmaDelta model and every value beyond Loihi 2's 16/24-bit widths."""
        if self._emulator is None:
            return []
        limits = self._emulator.limit_violations()
        return [
            {"sigma_delta_model": self.sigma_delta, **limits.robot(b)} for b in range(self._emulator.batch)
        ]

    def lava_processes(self, backend: str = "lava-cpu", host_delta: bool | None = None) -> SdnnChain:
        """The SDNN as Lava processes, Quantize -> netx ``hdf5.Network`` -> Dequantize, already connected.

        Connect a float observation source to ``chain.quantize.inp`` and ``chain.dequantize.out`` to where the
        actions go; feed the observation for K Lava steps per control step and read the last one's action, as
        ``neuroflyer.processes.closed_loop`` does. Nothing is compiled or started.
        """
        from neuroflyer.netx.run_config import require_backend

        require_backend(backend)
        return connect_sdnn(self.path, self.codec, backend=backend, host_delta=host_delta)

    def _emulator_for(self, batch: int) -> Emulator:
        if self._emulator is not None and self._emulator.batch == batch:
            return self._emulator
        if self._stepped:
            raise NetxError(
                f"{self.path}: this episode flies {self._emulator.batch} robot(s); reset() before acting for {batch}"
            )
        self._emulator = Emulator(self.net, batch=batch, sigma_delta=self.sigma_delta, meta=self.meta)
        return self._emulator
