"""Typed reading of the values stored in a netx file: each ``as_*`` returns a plain Python value of one kind
within its bounds, or raises ``NetxError`` with one line naming where, the field, what was expected and what
was found.

HDF5 hands back numpy scalars, 0-d and 1-element arrays, bytes and strings for what was written as one
number or text; these read the same. A bool is not a number here, nor a number a bool.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from neuroflyer.netx.errors import NetxError


def shown(value) -> str:
    """``value`` for an error message, at most 60 characters."""
    text = repr(value.tolist() if isinstance(value, np.ndarray) and value.size < 20 else value)
    return text if len(text) <= 60 else text[:57] + "..."


def _fail(where: str, name: str, expected: str, value):
    raise NetxError(f"{where}: {name} must be {expected}, got {shown(value)}")


def scalar(value):
    """A 1-element array or numpy scalar as the plain Python value it holds; anything else as it is."""
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(())[()]
    return value.item() if isinstance(value, np.generic) else value


_scalar = scalar


def as_int(value, where: str, name: str, low: int, high: int) -> int:
    """An integer in [low, high]."""
    v = _scalar(value)
    if isinstance(v, float) and math.isfinite(v) and v == int(v):
        v = int(v)  # some writers store counts as floats
    if not isinstance(v, int) or isinstance(v, bool) or not low <= v <= high:
        _fail(where, name, f"an integer in [{low}, {high}]", value)
    return int(v)


def as_float(value, where: str, name: str, low: float = -math.inf, high: float = math.inf, above_low=False):
    """A finite number in [low, high] (``above_low``: > low)."""
    v = _scalar(value)
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    ok = ok and (v > low if above_low else v >= low) and v <= high
    if not ok:
        bound = f"({low:g}, {high:g}]" if above_low else f"[{low:g}, {high:g}]"
        _fail(where, name, f"a finite number in {bound}", value)
    return float(v)


def as_bool(value, where: str, name: str) -> bool:
    """True or False."""
    v = _scalar(value)
    if not isinstance(v, bool):
        _fail(where, name, "true or false", value)
    return v


def as_floats(value, where: str, name: str, low=-math.inf, high=math.inf, sizes=None) -> np.ndarray:
    """A 1-d array (a scalar: one entry) of finite numbers in [low, high], of a length in ``sizes`` if given."""
    arr = np.asarray(value)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr) or arr.ndim > 1:
        _fail(where, name, "a list of numbers", value)
    arr = np.atleast_1d(arr).astype(np.float64)
    if sizes is not None and arr.size not in sizes:
        _fail(where, name, f"{' or '.join(map(str, sizes))} numbers", value)
    if not (np.isfinite(arr).all() and (arr >= low).all() and (arr <= high).all()):
        bound = f" in [{low:g}, {high:g}]" if math.isfinite(low) or math.isfinite(high) else ""
        _fail(where, name, f"finite numbers{bound}", value)
    return arr


def as_str(value, where: str, name: str) -> str:
    """Text (bytes are decoded as UTF-8)."""
    v = _scalar(value)
    if isinstance(v, bytes):
        try:
            v = v.decode("utf-8")
        except UnicodeDecodeError:
            _fail(where, name, "UTF-8 text", value)
    if not isinstance(v, str):
        _fail(where, name, "text", value)
    return v


def as_json(value, where: str, name: str) -> dict:
    """A JSON object stored as text."""
    text = as_str(value, where, name)
    try:
        data = json.loads(text)
    except ValueError:
        data = None
    if not isinstance(data, dict):
        _fail(where, name, "a JSON object", value)
    return data


@dataclass(frozen=True)
class Bound:
    """One scalar setting's kind and range: the one description the codec, the file reader and the recipe
    check a value against (``read``)."""

    kind: type
    """``int``, ``float``, ``bool`` or ``str``."""
    low: float = -math.inf
    """The smallest value (ints and floats)."""
    high: float = math.inf
    """The largest value (ints and floats)."""
    above_low: bool = False
    """Floats: the value must exceed ``low`` rather than reach it."""

    def read(self, value, where: str, name: str, high: float | None = None):
        """``value`` as a plain ``kind`` within the bounds (``high``, if given, replaces ``self.high``), or
        ``NetxError`` naming ``where`` and ``name``."""
        top = self.high if high is None else high
        if self.kind is bool:
            return as_bool(value, where, name)
        if self.kind is str:
            return as_str(value, where, name)
        if self.kind is int:
            return as_int(value, where, name, int(self.low), int(top))
        return as_float(value, where, name, self.low, top, above_low=self.above_low)
