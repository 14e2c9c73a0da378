"""The numbers the paper reports (Bertizzolo et al., INFOCOM 2020, §IV; MATH.md §5), to print beside ours.

Nothing here is a result of ours: these are the published values, quoted so REPORT.md can put
them side by side with what a sweep measured.
"""

from __future__ import annotations

# SwarmControl's throughput gain over the second-best scheme, per scenario (percent), and the
# schemes the paper compared against there.
PAPER_GAIN_PERCENT = {"s1": 52.0, "s2": 90.0, "s3": 208.0, "s5": 87.0, "s6": 231.0}
PAPER_BASELINES = {
    "s1": ("best_response", "no_control"),
    "s2": ("best_response", "no_control"),
    "s3": ("best_response", "no_control"),
    "s5": ("best_response", "no_control", "jotp"),
    "s6": ("best_response", "no_control", "jotp"),
}
PAPER_PROTOCOL = {
    "s1": "max-log-rate, hold mode, SC vs BR/NC (Fig. 7)",
    "s2": "max-log-rate, hold mode, SC vs BR/NC (Fig. 7)",
    "s3": "max-log-rate, hold mode, SC vs BR/NC (Fig. 7)",
    "s4": "max-log-rate vs min-power, 10 × 4-min runs (Fig. 9)",
    "s5": "max-log-rate, flight, SC vs BR/NC/JOTP, 10 × 2-min flights (Fig. 12)",
    "s6": "max-log-rate, flight, SC vs BR/NC/JOTP, 10 × 2-min flights (Fig. 12)",
}
PAPER_AVERAGE_GAIN_PERCENT = 159.0  # abstract; equals (87 + 231)/2 (MATH.md §5: an inference)
PAPER_RECONFIGURATION_S = 3.0  # "decomposition and re-distribution ... take less than 3 seconds"
PAPER_SESSION_STOP_S = 180.0  # Fig. 8: session 1 stopped after 180 s
PAPER_RELAY = {
    "node": "E",
    "power_gap_db": 20.0,  # E uses > 20 dB more power under max-log-rate than under min-power
    "forwarding_gain_percent": 20.0,  # and relays > 20 % more packets/s
    "throughput_gain_percent": 100.0,  # network throughput up to +100 % vs min-power
}
PAPER_SWITCH = ("under max-log-rate, session-2 nodes raise power and TCP rate after session 1 stops; "
                "under min-power they raise neither")

# The paper's scenario each registered scenario stands for: the random-access originals
# (`swarm_env.scenarios.paper`) and their FDM redesigns (`swarm_env.scenarios.fdm_world`). A name not
# listed stands for none of the paper's, so no claim of the paper applies to it.
PAPER_SCENARIO = {
    "s1": "s1", "s2": "s2", "s3": "s3", "s4": "s4", "s5": "s5", "s6": "s6",
    "s1_fdm": "s1", "s2_fdm": "s2", "s3_fdm": "s3", "s4_fdm": "s4", "s5_fdm": "s5", "s6_fdm": "s6",
}


def paper_scenario(name: str) -> str | None:
    """The paper's scenario (``"s1"`` … ``"s6"``) that the registered scenario ``name`` stands for, or None."""
    return PAPER_SCENARIO.get(name)
