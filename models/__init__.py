"""Controllers: the torch actor that PPO trains and the SDNN is converted from, and the classical PD baseline.

These are torch / numpy models, not Lava ProcessModels (those live beside each process in
``neuroflyer.processes``).
"""
