"""neuroflyer: reinforcement-learning control of NASA's Astrobee on neuromorphic hardware.

The public face, for a notebook::

    import neuroflyer as nf

    policy = nf.SdnnPolicy.load()                        # the shipped SDNN (or a path to your own netx file)
    action = policy.act(obs)                             # bit-exact with the Lava processes
    episodes = nf.fly(policy, task="undock", seeds=[100000], backend="lava-cpu")
    chain = policy.lava_processes()                      # Quantize -> SDNN -> Dequantize, for your own graph
    path = nf.convert(actor, out="actor.net", calibration=obs_array)   # any torch ReLU MLP

``SdnnPolicy`` (``neuroflyer.processes.policy``), ``fly`` (``neuroflyer.processes.flight``), ``convert``
(``neuroflyer.netx.convert``), ``ConversionRecipe`` (``neuroflyer.netx.recipe``), ``load_actor``
(``neuroflyer.models.actor``) and the shipped files' paths. They are imported on first use, so
``import neuroflyer`` stays cheap (Lava and torch are not).

The subsystems live in top-level folders of the repository and install under this namespace:
``neuroflyer.envs`` (MuJoCo simulation and task), ``neuroflyer.models`` (torch and classical controllers),
``neuroflyer.train`` (PPO), ``neuroflyer.netx`` (SDNN conversion, export, emulation), ``neuroflyer.processes``
(Lava processes and graphs) and ``neuroflyer.apps`` (the ``neuroflyer`` command line).
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = [
    "SHIPPED_POLICY",
    "SHIPPED_SDNN",
    "ConversionRecipe",
    "SdnnPolicy",
    "__version__",
    "convert",
    "fly",
    "load_actor",
]


def __getattr__(name: str):
    if name == "SdnnPolicy":
        from neuroflyer.processes.policy import SdnnPolicy

        return SdnnPolicy
    if name == "fly":
        from neuroflyer.processes.flight import fly

        return fly
    if name == "convert":
        from neuroflyer.netx.convert import convert

        return convert
    if name == "ConversionRecipe":
        from neuroflyer.netx.recipe import ConversionRecipe

        return ConversionRecipe
    if name == "load_actor":
        from neuroflyer.models.actor import load_actor

        return load_actor
    if name in ("SHIPPED_POLICY", "SHIPPED_SDNN"):
        from neuroflyer.models.shipped import DEFAULT_NET, DEFAULT_POLICY

        return DEFAULT_POLICY if name == "SHIPPED_POLICY" else DEFAULT_NET
    raise AttributeError(f"module 'neuroflyer' has no attribute {name!r}")
