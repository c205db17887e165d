"""The evaluation report: the paper's Tables I and II, its figures, energy, and the flights behind them.

``flights`` flies (backend, task, dynamics) jobs and turns each finished episode into a JSON record
(``store`` appends it to ``episodes.jsonl`` at once); ``aggregate`` reduces the records to one result per
(backend, task); ``eval_report`` writes results.json, trajectories.npz, the tables and the figures from them.
Energy figures come from a meter where one exists (``meters``) and from the documented operation-count model
(``neuroflyer.netx.energy_model``) otherwise; ``neuroflyer.netx.loihi2`` holds the Loihi 2 run options and the
profiler arithmetic.
"""
