"""neuroflyer: reinforcement-learning control of NASA's Astrobee on neuromorphic hardware.

The subsystems live in top-level folders of the repository and install under this namespace:
``neuroflyer.envs`` (MuJoCo simulation and task), ``neuroflyer.models`` (torch and classical controllers),
``neuroflyer.train`` (PPO), ``neuroflyer.netx`` (SDNN conversion, export, emulation), ``neuroflyer.processes``
(Lava processes) and ``neuroflyer.apps`` (graphs, evaluation, benchmarks behind the ``neuroflyer`` CLI).
"""

__version__ = "0.1.0"
