"""The paper's experiments and our own: sweeps, tables, plots and the `swarmcontrol` command.

    swarmcontrol                 # compare s1–s6 × 4 schemes × 3 seeds → results/compare/REPORT.md
    swarmcontrol list            # scenarios, controllers, objectives, experiments

Modules: `spec` (what one run is, its resumable key), `episode` (running it in a worker),
`events` (live objective switches, time budgets), `metrics` (trace → summary and per-step rows),
`engines` (local process pool, Ray), `store` (atomic run files, CSV/Parquet tables, manifest),
`stats` (mean ± 95 % t CI), `paper` (the published numbers), `plots`, `report`, `studies` (compare,
switch, relay, flight, scale) and `cli`. `train` and `rl` are the RL trainer's. See docs/experiments.md.
"""
