"""neuroflyer: reinforcement-learning control of NASA's Astrobee on neuromorphic hardware.

The public face, for a notebook::

    import neuroflyer as nf

    policy = nf.SdnnPolicy.load()                        # the shipped SDNN (or a path to your own netx file)
    action = policy.act(obs)                             # bit-exact with the Lava processes
    episodes = nf.fly(policy, task="undock", seeds=[100000], backend="lava-cpu")
    chain = policy.lava_processes()                      # Quantize -> SDNN -> Dequantize, for your own graph
    path = nf.convert(actor, out="actor.net", calibration=obs_array)   # any torch ReLU MLP
    path = nf.convert(actor, out="plain.net", recipe=nf.PLAIN)          # without the precision levers

``SdnnPolicy`` (``neuroflyer.processes.policy``), ``fly`` (``neuroflyer.processes.flight``), ``convert``,
``ConversionRecipe`` and its presets ``DEFAULT``, ``ASTROBEE`` and ``PLAIN`` (``neuroflyer.netx.recipe``;
``convert`` is ``neuroflyer.netx.convert``'s), ``load_actor``
(``neuroflyer.models.actor``) and the shipped files' paths are imported on first use (``_LAZY``), so
``import neuroflyer`` stays cheap (neither Lava nor torch). ``NeuroflyerError`` is the base of every error the
project raises for input or a run it cannot use: one line, no traceback needed.

The subsystems live in top-level folders of the repository and install under this namespace:
``neuroflyer.envs`` (MuJoCo simulation and task), ``neuroflyer.models`` (torch and classical controllers),
``neuroflyer.train`` (PPO), ``neuroflyer.netx`` (SDNN conversion, export, emulation), ``neuroflyer.processes``
(Lava processes and graphs) and ``neuroflyer.apps`` (the ``neuroflyer`` command line).
"""

from __future__ import annotations

import importlib

from neuroflyer.errors import NeuroflyerError

__version__ = "0.1.0"

_LAZY = {
    "SdnnPolicy": ("neuroflyer.processes.policy", "SdnnPolicy"),
    "fly": ("neuroflyer.processes.flight", "fly"),
    "convert": ("neuroflyer.netx.convert", "convert"),
    "ConversionRecipe": ("neuroflyer.netx.recipe", "ConversionRecipe"),
    "DEFAULT": ("neuroflyer.netx.recipe", "DEFAULT"),
    "PLAIN": ("neuroflyer.netx.recipe", "PLAIN"),
    "ASTROBEE": ("neuroflyer.netx.recipe", "ASTROBEE"),
    "load_actor": ("neuroflyer.models.actor", "load_actor"),
    "SHIPPED_POLICY": ("neuroflyer.models.shipped", "DEFAULT_POLICY"),
    "SHIPPED_SDNN": ("neuroflyer.models.shipped", "DEFAULT_NET"),
}
"""The face's names imported on first use: name -> (module, attribute). One line adds a name."""

__all__ = [  # literal, for the tools that read it without importing (tests/layering.py); = _LAZY's names + 2
    "ASTROBEE",
    "DEFAULT",
    "PLAIN",
    "SHIPPED_POLICY",
    "SHIPPED_SDNN",
    "ConversionRecipe",
    "NeuroflyerError",
    "SdnnPolicy",
    "__version__",
    "convert",
    "fly",
    "load_actor",
]


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'neuroflyer' has no attribute {name!r}")
    module, attribute = _LAZY[name]
    try:
        value = getattr(importlib.import_module(module), attribute)
    except AttributeError:
        raise AttributeError(f"neuroflyer.{name}: {module} has no {attribute} in this version") from None
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(__all__)  # the face, not the module's own machinery
