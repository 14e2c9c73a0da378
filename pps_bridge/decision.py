"""The decision plane: run a `controllers.Policy` on the register-plane view, write the solution tables.

Solution tables (one writer, the decision plane): LUT_S0 motion (``motion_mode``, ``velocity_mps``,
``position_m``), LUT_S1 physical (``tx_power_dbm``), LUT_S2 link (``message``: what the node
broadcasts to its neighbors), LUT_S3 network (``next_hop``), LUT_S4 transport (``set_rate``,
``source_rate_bps``). The action is checked against the node's action space with the environment's
own rule (finite values clipped into boxes, anything else rejected); a policy that raises or
returns an invalid action leaves the previous solution in place (it then goes stale, and the
node's watchdog holds position).
"""

from __future__ import annotations

import time
from typing import Any

from controllers.base import Policy, PolicySpec
from pps_bridge.register import RegisterPlane
from swarm_env.environment.actions import check_value

SOLUTION_LAYOUT = {
    "LUT_S0": ("motion_mode", "velocity_mps", "position_m"),
    "LUT_S1": ("tx_power_dbm",),
    "LUT_S2": ("message",),
    "LUT_S3": ("next_hop",),
    "LUT_S4": ("set_rate", "source_rate_bps"),
}


class DecisionPlane:
    """One policy, one node. ``decide(observation)`` returns the checked action or None."""

    def __init__(self, policy: Policy, spec: PolicySpec, register: RegisterPlane, writer: str = "decision") -> None:
        self.policy, self.spec, self.register, self.writer = policy, spec, register, writer
        self.decisions = 0
        self.failures = 0
        self.last_error = ""
        self.act_time_s: list[float] = []

    def decide(self, observation: dict[str, Any], period: int) -> dict[str, Any] | None:
        start = time.perf_counter()
        try:
            action = check_value(self.spec.action_space, self.policy.act(observation), self.spec.agent, "clip")
        except Exception as err:  # the policy is user code: its failure must not take the node down
            self.failures += 1
            self.last_error = f"{type(err).__name__}: {err}"
            return None
        self.act_time_s.append(time.perf_counter() - start)
        stamp = self.register.clock()
        for table, keys in SOLUTION_LAYOUT.items():
            self.register[table].write_many({k: action[k] for k in keys}, self.writer, stamp)
        self.register["LUT_S0"].write("period", period, self.writer, stamp)
        self.decisions += 1
        return action
