"""Channel parameters of a scenario: propagation, noise, the GMSK link and the channel plan.

Defaults are the paper's physical layer (2.4 GHz, 500 kHz, GMSK at 2 samples/symbol, 1024-byte
packets) with the numbers worked out in MATH.md §1.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from swarm_env.errors import ScenarioError, field_error

FADING_MODELS = ("none", "rician")
# Radio range: k is i's neighbor when the SNR of i -> k at i's full power (no interference) reaches
# this; 1024-byte GMSK packets then fail less than 1 % of the time (PER 1 % at 11.7 dB, MATH.md §1).
NEIGHBOR_SNR_DB = 12.0
INTERFERER_SETS = ("active", "all")
# "fdm": the paper's MAC — every radio with traffic transmits on its sub-band all period (GMSK bursts
# back to back, no carrier sense) and every co-band transmitter interferes (eq. 1). "random_access":
# uncoordinated on/off attempts with collision-driven backoff (swarm_env.network.mac), for studies.
MAC_MODELS = ("fdm", "random_access")


@dataclass(frozen=True)
class ChannelParams:
    """Everything the radio model needs besides node positions, powers and obstacles."""

    carrier_hz: float = 2.4e9
    bandwidth_hz: float = 500e3
    samples_per_symbol: int = 2
    packet_bytes: int = 1024
    # log-distance path loss: PL(d) = PL0 + 10 n log10(max(d, d0)/d0) + A_att
    path_loss_exponent: float = 2.0
    reference_distance_m: float = 1.0
    extra_attenuation_db: float = 0.0
    # default NLOS penalty for an obstacle that does not state its own
    obstacle_loss_db: float = 10.0
    # receiver: N = -174 dBm/Hz + 10 log10(B) + NF, plus background interference
    noise_figure_db: float = 8.0
    background_interference_dbm: float | None = None
    # randomness (seeded by the environment)
    shadowing_sigma_db: float = 0.0
    fading: str = "none"
    rician_k_db: float = 10.0
    # GMSK link ("truth")
    gmsk_bt: float = 0.35
    implementation_loss_db: float = 3.0
    # the optimizers' smooth capacity model c = W log2(1 + SINR/gap), capped at the raw bit rate
    capacity_bandwidth_hz: float = 250e3
    # channel plan: K sub-channels, adjacent-channel leakage factor; K = 1 is the paper's shared band
    num_channels: int = 1
    adjacent_channel_leakage: float = 1e-3
    # who interferes: nodes that transmit this period ("active") or every node ("all", paper eq. 1)
    interferers: str = "active"
    # medium access: see MAC_MODELS
    mac: str = "random_access"
    # σ (dB) of the Gaussian error on what a node measures (gains, SINR, interference readings)
    measurement_noise_db: float = 0.0

    @property
    def raw_bit_rate_bps(self) -> float:
        """GMSK carries one bit per symbol; the symbol rate is bandwidth / samples per symbol."""
        return self.bandwidth_hz / self.samples_per_symbol

    @property
    def packet_bits(self) -> int:
        return 8 * self.packet_bytes

    def validate(self, prefix: str = "channel") -> None:
        """Raise ScenarioError naming the first bad field."""
        positive = (
            "carrier_hz",
            "bandwidth_hz",
            "reference_distance_m",
            "capacity_bandwidth_hz",
            "gmsk_bt",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise field_error(f"{prefix}.{name}", value, "a finite number > 0")
        for name in ("samples_per_symbol", "packet_bytes", "num_channels"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise field_error(f"{prefix}.{name}", value, "an integer >= 1")
        for name in ("path_loss_exponent", "noise_figure_db", "shadowing_sigma_db", "measurement_noise_db"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise field_error(f"{prefix}.{name}", value, "a finite number >= 0")
        for name in ("extra_attenuation_db", "obstacle_loss_db", "implementation_loss_db", "rician_k_db"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise field_error(f"{prefix}.{name}", value, "a finite number")
        bg = self.background_interference_dbm
        if bg is not None and not (isinstance(bg, (int, float)) and math.isfinite(bg)):
            raise field_error(f"{prefix}.background_interference_dbm", bg, "null or a finite number (dBm)")
        if not (0.0 <= self.adjacent_channel_leakage <= 1.0):
            raise field_error(f"{prefix}.adjacent_channel_leakage", self.adjacent_channel_leakage, "[0, 1]")
        if self.fading not in FADING_MODELS:
            raise field_error(f"{prefix}.fading", self.fading, FADING_MODELS)
        if self.interferers not in INTERFERER_SETS:
            raise field_error(f"{prefix}.interferers", self.interferers, INTERFERER_SETS)
        if self.mac not in MAC_MODELS:
            raise field_error(f"{prefix}.mac", self.mac, MAC_MODELS)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], prefix: str = "channel") -> ChannelParams:
        if not isinstance(data, dict):
            raise field_error(prefix, data, "a mapping of channel parameters")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise field_error(
                f"{prefix}.{unknown[0]}", data[unknown[0]], f"one of the fields {sorted(known)}"
            )
        try:
            params = cls(**data)
        except TypeError as exc:  # pragma: no cover - guarded by the field check above
            raise ScenarioError(f"{prefix}: {exc}") from exc
        params.validate(prefix)
        return params
