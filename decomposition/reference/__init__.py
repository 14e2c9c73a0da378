"""The centralized reference solver of the Control Framework (MATH.md §3): ground truth for the gap.

    sol = solve_centralized(Directive(objective="max_log_rate"), scenario, NetworkState.from_scenario(scenario))
"""

from decomposition.reference.common import (
    CentralizedSolution,
    InfeasibleDirective,
    InfeasibleDirectiveError,
    rate_gap,
)
from decomposition.reference.min_power import closed_form_power, solve_min_power_lp, spectral_radius_df
from decomposition.reference.solve import LARGE_LINKS, solve_centralized

__all__ = [
    "LARGE_LINKS", "CentralizedSolution", "InfeasibleDirective", "InfeasibleDirectiveError", "closed_form_power",
    "rate_gap", "solve_centralized", "solve_min_power_lp", "spectral_radius_df",
]
