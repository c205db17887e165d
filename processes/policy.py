"""``SdnnPolicy``: a converted actor's netx file as a policy to call from a notebook, or to wire into Lava.

::

    policy = SdnnPolicy.load(path)       # checked as every backend checks it (netx.validate.load_converted)
    policy.reset()                       # a fresh episode: network state zero, the host's Lava-step clock at 0
    a = policy.act(obs)                  # one control step: encode, K Lava steps, decode (the emulator)
    policy.activity()                    # per layer since reset: graded spikes and synaptic operations
    chain = policy.lava_processes()      # Quantize -> Sdnn -> Dequantize, connected, for a Lava graph

``act`` is the bit-exact emulator (``neuroflyer.netx.emulator_controller``) on the same input path as the Lava
processes (``host`` by default, the chip's graph: the host Delta-encodes with 16-bit messages), so its actions
equal theirs when both are fed the same observations at the same Lava steps (the host codec's timing).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.netx.emulator_counts import Counts
from neuroflyer.netx.errors import NetxError
from neuroflyer.netx.host import HostCodec
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import NetxNetwork
from neuroflyer.netx.run_config import HOST_INPUT, LavaOptions, check_input_path
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL, check_model
from neuroflyer.netx.validate import check_environment, load_converted
from neuroflyer.processes.closed_loop import Flown, SdnnChain, connect_sdnn


class SdnnPolicy:
    """A netx SDNN with the project's host codec: observations in, actions in [-1, 1] out.

    Args:
        path: the netx file (``load`` checks it first).
        net: its network (``netx.network.load_network``).
        meta: its metadata, host codec included.
        sigma_delta: the SigmaDelta arithmetic of ``act``: ``chip`` (lava 0.10.0's stock model, the default) or
            ``corrected`` (``netx.sigma_delta``).
        input_path: ``host`` (the chip's graph, the default) or ``netx`` (``netx.run_config.INPUT_PATHS``), for
            ``act``, ``fly`` and ``lava_processes`` alike.
    """

    def __init__(
        self,
        path: Path,
        net: NetxNetwork,
        meta: SdnnMetadata,
        sigma_delta: str = DEFAULT_MODEL,
        input_path: str = HOST_INPUT,
    ):
        self.path, self.net, self.meta = Path(path), net, meta
        self.sigma_delta = check_model(sigma_delta)
        self.input_path = check_input_path("emulator", input_path)
        self._controller: EmulatorController | None = None
        self._stepped = False

    @classmethod
    def load(
        cls, path: str | Path | None = None, sigma_delta: str = DEFAULT_MODEL, input_path: str = HOST_INPUT
    ) -> SdnnPolicy:
        """The policy of a netx file written by ``convert``, of any sizes (None: the shipped Astrobee SDNN).

        Raises:
            NetxError: the file is missing, damaged, or not a converted actor, in one line naming the field.
        """
        from neuroflyer.models.shipped import DEFAULT_NET

        path = Path(path) if path is not None else DEFAULT_NET
        net, meta = load_converted(path)
        return cls(path, net, meta, sigma_delta, input_path)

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
        if self._controller is not None:
            self._controller.reset()
        self._stepped = False

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One control step for one robot, (obs_dim,) -> (action_dim,), or for B at once, (B, obs_dim) ->
        (B, action_dim). State carries over between calls until ``reset``; B is fixed within an episode."""
        obs = self._real(obs)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if batch.ndim != 2 or batch.shape[1] != self.obs_dim or not len(batch):
            raise NetxError(
                f"{self.path}: act takes ({self.obs_dim},) or (B, {self.obs_dim}) with B >= 1, got {obs.shape}"
            )
        if not np.isfinite(batch).all():  # the Lava quantize process refuses these too
            raise NetxError(
                f"{self.path}: act takes finite observations, got {batch[~np.isfinite(batch)][:3]}"
            )
        action = self._controller_for(len(batch))(batch)
        self._stepped = True
        return action[0] if single else action

    __call__ = act
    """A policy is a controller (``neuroflyer.envs.controller``): ``fly`` calls it with (N, obs_dim)."""

    def episode_counts(self) -> list[dict]:
        """Per robot since ``reset``: the SigmaDelta model, the input path and every value beyond Loihi 2's
        16/24-bit widths."""
        return [] if self._controller is None else self._controller.episode_counts()

    def activity(self) -> Counts:
        """Per layer since ``reset``: graded spikes sent and synaptic operations per inference (one Lava step of
        the network for one robot), beside a dense evaluation's multiply-accumulates (``netx.emulator_counts``).

        Raises:
            NetxError: nothing was computed since ``reset``.
        """
        if self._controller is None or not self._stepped:
            raise NetxError(f"{self.path}: no activity yet; act() first")
        return self._controller.emulator.counts()

    def fresh(self) -> SdnnPolicy:
        """A policy of the same file and settings at the start of an episode, sharing this one's network and
        metadata (read only); this one's episode is left as it is."""
        return type(self)(self.path, self.net, self.meta, self.sigma_delta, self.input_path)

    def __repr__(self) -> str:
        sizes = "-".join(str(n) for n in (self.net.n_in, *(layer.n_out for layer in self.net.layers[1:])))
        if self._stepped:
            episode = f"mid-episode, {self._controller.emulator.batch} robot(s)"
        else:
            episode = "fresh episode"
        return (
            f"SdnnPolicy({str(self.path)!r}, {sizes}, K={self.codec.steps_per_control}, "
            f"input_path={self.input_path!r}, sigma_delta={self.sigma_delta!r}; {episode})"
        )

    def lava_options(self, backend: str = "lava-cpu", **changes) -> LavaOptions:
        """The Lava run options of this policy on ``backend``: its SigmaDelta model and input path, with
        ``changes`` (``sdnn_model``, ``stall_s``) applied; checked (``netx.run_config.LavaOptions``)."""
        return LavaOptions(backend, self.sigma_delta, self.input_path, **changes)

    def flown(self) -> Flown:
        """The file, its network and metadata as this policy holds them, for the closed loop (no new read)."""
        return Flown(self.path, self.net, self.meta)

    def lava_processes(self, backend: str = "lava-cpu") -> SdnnChain:
        """The SDNN as Lava processes, Quantize -> ``Sdnn`` -> Dequantize, already connected.

        Connect a float observation source to ``chain.quantize.inp`` and ``chain.dequantize.out`` to where the
        actions go; feed the observation for K Lava steps per control step and read the last one's action, as
        ``neuroflyer.processes.closed_loop`` does. Nothing is compiled or started. Run it under
        ``neuroflyer.netx.run_config.sim_config(sigma_delta, sdnn_model=...)`` (the SDNN in one process by
        default, or netx's blocks) or ``loihi2_config`` (netx's blocks on the chip).
        """
        from neuroflyer.netx.run_config import require_backend

        require_backend(backend)  # NetxError names the backends
        return connect_sdnn(self.path, self.codec, self.lava_options(backend), network=self.net)

    def _real(self, obs) -> np.ndarray:
        """``obs`` as float64, refused (``NetxError``) where the cast would lose or invent something."""
        try:
            array = np.asarray(obs)
        except (TypeError, ValueError) as exc:  # ragged nested lists
            raise NetxError(f"{self.path}: act takes an array of numbers: {exc}") from None
        if array.dtype.kind not in "biuf":  # a complex observation would lose its imaginary part
            raise NetxError(f"{self.path}: act takes real numbers, got {array.dtype} values")
        return array.astype(np.float64, copy=False)

    def _controller_for(self, batch: int) -> EmulatorController:
        current = None if self._controller is None else self._controller.emulator.batch
        if current == batch:
            return self._controller
        if self._stepped:
            raise NetxError(
                f"{self.path}: this episode flies {current} robot(s); reset() before acting for {batch}"
            )
        self._controller = EmulatorController.of_network(
            self.path, self.net, self.meta, batch, self.sigma_delta, self.input_path
        )
        return self._controller
