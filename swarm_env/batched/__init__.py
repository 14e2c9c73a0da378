"""The batched world: B independent worlds of one scenario stepped as array operations over
(world, node, link), built layer by layer on the single env's formulas. So far:
- kinematic flight with the safety layer, `BatchedKinematicFlight`;
- the radio, `BatchedRadioModel`;
- the FDM world's on-air set, `fdm_on_air_batched`;
- the FDM world's route-link goodputs, `fdm_link_goodput_batched` (with `route_links_batched`);
- the sub-band plan, `BatchedSubBands` (the single plan per world, cached by route table);
- session paths, `hop_indices_batched`;
- the fluid data plane, `advance_flow_batched`, and AIMD, `next_source_rates_batched`;
- the lossy neighbour message channel, `BatchedMessageChannel` (single worlds reset on their own).
Each equals the single env's layer world by world (tests/flight, tests/radio, tests/network, tests/messages)."""

from swarm_env.batched.channels import BatchedSubBands
from swarm_env.batched.flight import BatchedKinematicFlight, BatchedSafetyFilter
from swarm_env.batched.flow import BatchedFlowResult, advance_flow_batched, validate_batched_next_hop
from swarm_env.batched.goodput import fdm_link_goodput_batched, route_links_batched
from swarm_env.batched.messages import BatchedInbox, BatchedMessageChannel
from swarm_env.batched.on_air import fdm_on_air_batched
from swarm_env.batched.radio import BatchedRadioModel, BatchedRadioState
from swarm_env.batched.routing import hop_indices_batched
from swarm_env.batched.transport import next_source_rates_batched
from swarm_env.batched.worlds import check_num_worlds

__all__ = [
    "BatchedFlowResult",
    "BatchedInbox",
    "BatchedKinematicFlight",
    "BatchedMessageChannel",
    "BatchedRadioModel",
    "BatchedRadioState",
    "BatchedSafetyFilter",
    "BatchedSubBands",
    "advance_flow_batched",
    "check_num_worlds",
    "fdm_link_goodput_batched",
    "fdm_on_air_batched",
    "hop_indices_batched",
    "next_source_rates_batched",
    "route_links_batched",
    "validate_batched_next_hop",
]
