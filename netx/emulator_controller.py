"""The SDNN in the bit-exact fixed-point emulator as a batched controller for ``neuroflyer.envs.fly``.

It carries the network's state from one control step to the next, as the network on Loihi 2 does, and feeds
it what the Lava closed loop feeds it (``neuroflyer.processes.closed_loop``), so the two fly bit for bit alike:
on the ``host`` input path (the chip's) the host's Delta encoder (``netx.host.HostCodec.delta_encode``: 16-bit
messages, the remainder carried) feeds the first Dense, as the quantize process does; on the ``netx`` path the
quantized observation goes into the file's Input block (``Emulator.act``). Every emulator flight here goes
through it: the backend, the frontier, the fine-tuning rollouts and the replay of a Lava episode's counts.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from neuroflyer.envs.controller import Controller
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.host_encoder import HostEncoder, ReferenceEncoder, host_encoder
from neuroflyer.netx.metadata import SdnnMetadata
from neuroflyer.netx.network import NetxNetwork
from neuroflyer.netx.run_config import HOST_INPUT, NETX_INPUT, check_input_path
from neuroflyer.netx.sigma_delta import DEFAULT_MODEL


class EmulatorController(Controller):
    """``emulator.act`` as a controller: ``reset()`` zeroes the network, ``obs -> actions`` is one control step.

    Each episode's ``counts`` get the SigmaDelta model's name and the values beyond Loihi 2's widths.
    """

    def __init__(self, emulator: Emulator, host_vth: int | None = None):
        """``host_vth``: encode on the host with the Input block's threshold (state units); the emulator then
        holds the network without its Input block. None: ``emulator.act`` (the Input block in the network)."""
        self.emulator = emulator
        self.host_vth = host_vth
        self.input_path = NETX_INPUT if host_vth is None else HOST_INPUT
        self.messages_saturated = 0
        """Host encoder: messages saturated at 16 bits since ``reset``."""
        self._enc: HostEncoder | ReferenceEncoder | None = None
        self._enc_q = self._silence = None
        self._enc_saturated = 0
        self.trace: list | None = None
        """Set to a list to record each Lava step's ``(host message, output)`` on the host input path."""

    @classmethod
    def from_file(
        cls,
        net_path: str | Path,
        batch: int = 1,
        steps_per_control: int | None = None,
        sigma_delta: str = DEFAULT_MODEL,
        input_path: str = NETX_INPUT,
    ) -> EmulatorController:
        """A converted actor's netx file, checked as every backend checks it (``netx.validate.load_astrobee_sdnn``).

        ``steps_per_control`` overrides the file's K (1 is the pipelined mode), as the Lava closed loop allows;
        ``sigma_delta`` picks the SigmaDelta arithmetic (``neuroflyer.netx.sigma_delta``; default ``chip``, lava
        0.10.0's stock model, which reproduces lava-dl's hardware-test ground truth); ``input_path`` is ``host``
        (the chip's, as every Lava backend flies by default) or ``netx`` (``neuroflyer.netx.run_config``).
        """
        from neuroflyer.netx.validate import load_astrobee_sdnn

        net, meta = load_astrobee_sdnn(net_path)
        if steps_per_control is not None:
            meta = dataclasses.replace(meta, codec=meta.codec.replace(steps_per_control=steps_per_control))
        return cls.of_network(net_path, net, meta, batch, sigma_delta, input_path)

    @classmethod
    def of_network(
        cls,
        net_path: str | Path,
        net: NetxNetwork,
        meta: SdnnMetadata,
        batch: int = 1,
        sigma_delta: str = DEFAULT_MODEL,
        input_path: str = NETX_INPUT,
    ) -> EmulatorController:
        """The controller of a checked file's network and metadata (of any sizes); arguments as ``from_file``."""
        host_vth = None
        if check_input_path("emulator", input_path) == HOST_INPUT:
            host_vth = int(net.layers[0].vth)
            net = net.without_input()  # the Dense layers, fed by the host's messages
        return cls(Emulator(net, batch=batch, sigma_delta=sigma_delta, meta=meta), host_vth)

    def reset(self) -> None:
        """Zero the network state, as a freshly started Lava network is."""
        self.emulator.reset()
        if self._enc is not None:
            self._enc.reset()
        self._enc_q, self.messages_saturated = None, 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.host_vth is None:
            return self.emulator.act(obs)
        emu, trace = self.emulator, self.trace
        for q in emu.control_inputs(obs):
            message = self._host_messages(q)
            y = emu.step(message, output=trace is not None)  # only the last step's output is read
            if trace is not None:
                trace.append((message if message is self._silence else message.copy(), y))
        return emu.host_plan().decode(emu.output())

    def _host_messages(self, q: np.ndarray) -> np.ndarray:
        """The host Delta encoder's messages for input ``q`` (``HostCodec.delta_encode``), its state carried
        (``netx.host_encoder``: in place; a scratch array, or ``_silence``).

        Fed the same ``q`` again (``control_inputs`` yields one array while the observation is held), an entry
        whose residue is 0 or below the threshold sends nothing and keeps its state (its delta is its residue),
        as after a step that saturated nothing every entry does: either it sent its whole delta (residue 0) or
        nothing (residue = delta below the threshold). So the call is skipped after such a step; after one that
        saturated, the encoder runs again on the robots that saturated alone (``HostEncoder.encode_again``). A
        test checks both against the encoder run every step.
        """
        if q is self._enc_q and not self._enc_saturated:
            return self._silence
        if self._enc is None or self._enc.act.shape != q.shape:
            codec = self.emulator.meta.codec
            self._enc = host_encoder(q.shape, self.host_vth, int(codec.message_bits))
            self._silence = self._enc.silence
        again = q is self._enc_q and hasattr(self._enc, "encode_again")
        message, n = self._enc.encode_again() if again else self._enc.encode(q)
        self._enc_q, self._enc_saturated = q, n
        self.messages_saturated += n
        return message

    def episode_counts(self) -> list[dict]:
        """Per robot: ``sigma_delta_model``, ``input_path`` and the limit violations since ``reset``
        (``limit_violations``, the total, and ``limit_violations_by_layer``)."""
        limits = self.emulator.limit_violations()
        model = self.emulator.sigma_delta
        extra = {"sigma_delta_model": model, "input_path": self.input_path}
        return [{**extra, **limits.robot(b)} for b in range(self.emulator.batch)]


def replay_counts(
    net_path: str | Path,
    observations: np.ndarray,
    steps_per_control: int,
    sigma_delta: str = DEFAULT_MODEL,
    input_path: str = NETX_INPUT,
    loaded: tuple[NetxNetwork, SdnnMetadata] | None = None,
) -> dict:
    """The emulator's ``episode_counts`` of one robot for an episode flown elsewhere (a Lava run).

    The episode's observations go through ``act``, which feeds the network exactly what the Lava closed loop
    fed it (the two are bit-exact), so the counts are those of the network inside that run, hidden layers
    included, which no host process sees. ``loaded``: the file's network and metadata, already read and
    checked (None: read here).
    """
    if loaded is None:
        controller = EmulatorController.from_file(net_path, 1, steps_per_control, sigma_delta, input_path)
    else:
        net, meta = loaded
        meta = dataclasses.replace(meta, codec=meta.codec.replace(steps_per_control=steps_per_control))
        controller = EmulatorController.of_network(net_path, net, meta, 1, sigma_delta, input_path)
    for obs in np.asarray(observations):
        controller(obs[None])
    return controller.episode_counts()[0]
