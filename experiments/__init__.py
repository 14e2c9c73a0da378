"""The paper's experiments and our own: sweeps, tables, plots and the `swarmcontrol` command."""
