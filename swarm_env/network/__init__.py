"""Network layer: single-path routing tables, the fluid data plane and TCP-like source rates.

* ``routing``: next-hop tables (S, N), min-hop / least-cost / widest routes, path tracing, hop indices.
* ``flow``: one control period of per-session queues over time-shared radios (``advance_flow``), and
  MATH.md §1's closed-form delivered rate (``fluid_delivered_rate_bps``).
* ``transport``: AIMD source rates, with controller-set rates taking precedence where given.
"""

from swarm_env.network.channels import assign_sub_bands, in_link_conflicts
from swarm_env.network.flow import (
    AIRTIME_RULES,
    FlowStepResult,
    advance_flow,
    fluid_delivered_rate_bps,
    link_load_bps,
    weighted_max_min_share,
)
from swarm_env.network.mac import backoff_cap
from swarm_env.network.routing import (
    NO_HOP,
    hop_indices,
    min_hop_routes,
    on_path_mask,
    path_links,
    routable_mask,
    session_links,
    shortest_path_routes,
    trace_path,
    trace_session_paths,
    validate_next_hop,
    widest_path_routes,
)
from swarm_env.network.transport import (
    AimdParams,
    aimd_update,
    controller_rate_mask,
    loss_signal,
    next_source_rates,
    resolve_source_rates,
)

__all__ = [
    "AIRTIME_RULES",
    "NO_HOP",
    "AimdParams",
    "FlowStepResult",
    "advance_flow",
    "aimd_update",
    "assign_sub_bands",
    "backoff_cap",
    "controller_rate_mask",
    "fluid_delivered_rate_bps",
    "hop_indices",
    "in_link_conflicts",
    "link_load_bps",
    "loss_signal",
    "min_hop_routes",
    "next_source_rates",
    "on_path_mask",
    "path_links",
    "resolve_source_rates",
    "routable_mask",
    "session_links",
    "shortest_path_routes",
    "trace_path",
    "trace_session_paths",
    "validate_next_hop",
    "weighted_max_min_share",
    "widest_path_routes",
]
