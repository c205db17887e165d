"""The host codec's ``encode`` at one Lava step for all robots and its ``decode``, for one batch size: the same
arithmetic as ``netx.host.HostCodec`` with its constants held as full arrays of the operands' shape.

numpy converts a Python scalar operand and broadcasts a row on every call, which costs more than the arithmetic
on a few robots' observations; an array of the operand's shape holding the same values gives the same floats
(each element is the same IEEE operation on the same two numbers). ``act`` encodes once per control step and
decodes once, for every robot, so the emulator keeps one plan per batch size. A test checks both against the
codec.
"""

from __future__ import annotations

import numpy as np

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.host import HostCodec


class HostPlan:
    """``codec.encode(obs, t)`` for one int ``t`` and ``codec.decode(y)`` on (B, n) and (B, n_out) arrays.

    Args:
        codec: the file's host codec.
        batch: B, robots.
        obs_dim, action_dim: n and n_out.
    """

    def __init__(self, codec: HostCodec, batch: int, obs_dim: int, action_dim: int) -> None:
        self.codec = codec
        shape, out_shape = (batch, obs_dim), (batch, action_dim)
        self.obs_shape = shape
        """(B, n): the observations ``encode`` takes."""

        def full(value, like=shape) -> np.ndarray:
            return np.ascontiguousarray(np.broadcast_to(np.asarray(value, np.float64), like))

        self._dither = None
        if codec.dither and codec.dither_signs.size:  # dither_offset's values at even and odd control steps
            self._dither = [full(codec.dither_offset(c)) for c in (0, 1)]
        gain, limit = float(codec.input_gain), float(codec.obs_limit)
        self._limit = None
        if limit and limit < fp.saturation_point(gain):
            self._limit, self._neg_limit = full(limit), full(-limit)
        if codec.input_scales.size:
            gain = gain * codec.input_scales
        self._gain = full(gain * (1 << fp.INPUT_EXP))
        self._int_limit, self._neg_int_limit = full(fp.INPUT_INT_LIMIT), full(-fp.INPUT_INT_LIMIT)
        self._x = np.zeros(shape)
        self._tmp = np.zeros(shape)
        self._over = np.zeros(shape, bool)
        self._clipped = np.zeros(shape, bool)

        self._out_unit = full(float(1 << fp.OUTPUT_EXP), out_shape)
        self._scale, self._bias = full(codec.output_scale, out_shape), full(codec.output_bias, out_shape)
        self._low, self._high = full(codec.action_low, out_shape), full(codec.action_high, out_shape)

    def encode(self, obs: np.ndarray, t: int) -> tuple[np.ndarray, int]:
        """``codec.encode(obs, t)`` for float64 ``obs`` (B, n) and one 1-based Lava step ``t``: a new int32 array
        and the entries saturated."""
        codec, x = self.codec, self._x
        if self._dither is not None:
            np.add(obs, self._dither[codec.clock.control_step(t) % 2], out=x)
        else:
            np.copyto(x, obs)
        clipped = None
        if self._limit is not None:
            clipped = self._clipped
            np.abs(x, out=self._tmp)
            np.greater(self._tmp, self._limit, out=clipped)
            np.maximum(x, self._neg_limit, out=x)
            np.minimum(x, self._limit, out=x)
        ramp = codec.ramp(t)
        if ramp != 1.0:
            np.multiply(x, ramp, out=x)
        np.multiply(x, self._gain, out=x)
        np.rint(x, out=x)
        np.abs(x, out=self._tmp)
        over = np.greater(self._tmp, self._int_limit, out=self._over)
        if clipped is not None:
            np.logical_or(over, clipped, out=over)
        n_saturated = int(np.count_nonzero(over))
        np.maximum(x, self._neg_int_limit, out=x)
        np.minimum(x, self._int_limit, out=x)
        return x.astype(np.int32), n_saturated

    def decode(self, y_int: np.ndarray) -> np.ndarray:
        """``codec.decode(y_int)`` for the final Sigma's (B, n_out) integers: a new float64 array."""
        a = np.divide(y_int, self._out_unit)
        np.divide(a, self._scale, out=a)
        np.add(a, self._bias, out=a)
        if self.codec.head == "tanh":
            np.tanh(a, out=a)
        if self.codec.clip_actions:
            np.maximum(a, self._low, out=a)
            np.minimum(a, self._high, out=a)
        return a
