"""The one exception the netx tools raise for input they cannot use."""

from __future__ import annotations

from neuroflyer.errors import NeuroflyerError


class NetxError(NeuroflyerError, ValueError):
    """A netx file, conversion input or option that cannot be used; the message names the problem.

    Raised before any Lava process starts, so a command line can print it and exit with status 2.
    """
