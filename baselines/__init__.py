"""`gridhvac compare`: the paper's comparison regenerated (installed as ``gridhvac_env.baselines``).

* :mod:`gridhvac_env.baselines.compare` — agents × scenarios × days, aggregation, the table;
* :mod:`gridhvac_env.baselines.figures` — the paper's Figs. 9-14 style;
* :mod:`gridhvac_env.baselines.reference` — the paper's published numbers.
"""
