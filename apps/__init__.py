"""Applications behind the ``neuroflyer`` CLI: flying episodes, evaluation, Lava graphs and benchmarks."""
