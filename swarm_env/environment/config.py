"""Options of the environment, validated once, with errors that name the option."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from swarm_env.errors import ScenarioError, field_error
from swarm_env.radio.params import NEIGHBOR_SNR_DB

OBJECTIVES = ("max_log_rate", "min_power", "max_sum_rate")
REWARD_SPLITS = ("shared", "local")
PHYSICS = ("pybullet", "kinematic")
OUT_OF_BOUNDS_RULES = ("clip", "raise")
RENDER_MODES = ("rgb_array", "human")
# The quadrotor's attitude dynamics need 240 Hz; a point mass with speed and acceleration limits is
# integrated exactly enough at 20 Hz (0.05 s steps at 2 m/s^2 move 2.5 mm), which keeps large swarms fast.
DEFAULT_PHYSICS_HZ = {"pybullet": 240.0, "kinematic": 20.0}

FDM_CONTROL_RANGE_SNR_DB = 0.0  # the control range the FDM world defaults to

@dataclass(frozen=True)
class EnvConfig:
    """Everything about an episode that is not the scenario itself."""

    physics: str = "pybullet"
    objective: str = "max_log_rate"
    reward_split: str = "shared"
    max_periods: int | None = None  # None: the scenario's max_periods
    message_size: int = 8
    message_loss: float = 0.0
    message_delay_steps: int = 1
    max_neighbors: int = 16
    neighbor_snr_db: float = NEIGHBOR_SNR_DB  # radio range: SNR at the sender's maximum power
    # control range: messages are heard where the sender's full-power SNR reaches this (None: 0 dB in
    # the FDM world, FDM_CONTROL_RANGE_SNR_DB, the radio range under random access). A robust control
    # channel (low rate, spread) is heard below the data link's range, so receivers can price the
    # interferers they cannot decode data from — in the FDM world every co-band radio interferes
    control_range_snr_db: float | None = None
    # a ``sub_band`` action (MAC layer: a controller asks for its radio's sub-band; K = the channel
    # plan's rule). None: in the FDM world only, where the plan is a per-transmitter band choice
    sub_band_actions: bool | None = None
    action_out_of_bounds: str = "clip"
    render_mode: str | None = None
    battery_autonomy_s: float = 1200.0  # Intel Aero: about 20 minutes of flight
    physics_hz: float | None = None  # None: 240 Hz for pybullet, 20 Hz for the kinematic point mass

    @property
    def resolved_physics_hz(self) -> float:
        if self.physics_hz is not None:
            return float(self.physics_hz)
        return DEFAULT_PHYSICS_HZ[self.physics]

    def __post_init__(self) -> None:
        if self.physics not in PHYSICS:
            raise field_error("physics", self.physics, PHYSICS)
        if self.objective not in OBJECTIVES:
            raise field_error("objective", self.objective, OBJECTIVES)
        if self.reward_split not in REWARD_SPLITS:
            raise field_error("reward_split", self.reward_split, REWARD_SPLITS)
        if self.max_periods is not None and (
            not isinstance(self.max_periods, int) or isinstance(self.max_periods, bool) or self.max_periods < 1
        ):
            raise field_error("max_periods", self.max_periods, "null or an integer >= 1")
        if not isinstance(self.message_size, int) or self.message_size < 0:
            raise field_error("message_size", self.message_size, "an integer >= 0")
        if not isinstance(self.message_loss, (int, float)) or not 0.0 <= self.message_loss <= 1.0:
            raise field_error("message_loss", self.message_loss, "a probability in [0, 1]")
        if not isinstance(self.message_delay_steps, int) or self.message_delay_steps < 1:
            raise field_error("message_delay_steps", self.message_delay_steps, "an integer >= 1")
        if not isinstance(self.max_neighbors, int) or self.max_neighbors < 1:
            raise field_error("max_neighbors", self.max_neighbors, "an integer >= 1")
        if not isinstance(self.neighbor_snr_db, (int, float)) or not math.isfinite(self.neighbor_snr_db):
            raise field_error("neighbor_snr_db", self.neighbor_snr_db, "a finite number of dB")
        if self.control_range_snr_db is not None and not (
            isinstance(self.control_range_snr_db, (int, float)) and math.isfinite(self.control_range_snr_db)
        ):
            raise field_error("control_range_snr_db", self.control_range_snr_db, "null or a finite number of dB")
        if self.sub_band_actions not in (None, True, False):
            raise field_error("sub_band_actions", self.sub_band_actions, "null, true or false")
        if self.action_out_of_bounds not in OUT_OF_BOUNDS_RULES:
            raise field_error("action_out_of_bounds", self.action_out_of_bounds, OUT_OF_BOUNDS_RULES)
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise field_error("render_mode", self.render_mode, (None, *RENDER_MODES))
        if self.physics_hz is not None and (
            not isinstance(self.physics_hz, (int, float)) or not math.isfinite(self.physics_hz) or self.physics_hz <= 0
        ):
            raise field_error("physics_hz", self.physics_hz, "null or a finite number of Hz > 0")
        if not isinstance(self.battery_autonomy_s, (int, float)) or self.battery_autonomy_s <= 0:
            raise field_error("battery_autonomy_s", self.battery_autonomy_s, "a number of seconds > 0")

    @classmethod
    def from_options(cls, **options: Any) -> EnvConfig:
        known = [f.name for f in fields(cls)]
        for key in options:
            if key not in known:
                raise ScenarioError(f"{key}: unknown environment option; allowed options: {', '.join(known)}")
        return cls(**options)
