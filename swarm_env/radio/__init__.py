"""The radio model: path loss, obstacles, shadowing/fading, noise, SINR, GMSK goodput, capacity.

One implementation of each formula for the whole project; controllers, optimizers and the bridge
import these functions rather than re-deriving them. :class:`RadioModel` composes them over all
node pairs for the environment.
"""

from swarm_env.radio.capacity import (
    GapFit,
    capacity_bps,
    capacity_sinr_derivative,
    fit_gap,
    shannon_capacity_bps,
)
from swarm_env.radio.fading import draw_rician_power_gain, draw_shadowing_db
from swarm_env.radio.gmsk import (
    MUROTA_HIRADE_TABLE,
    bit_error_probability,
    ebn0_from_sinr,
    gmsk_goodput_bps,
    goodput_band,
    murota_hirade_coefficient,
    packet_error_rate,
    packet_success_probability,
    sinr_for_bit_error_probability,
    sinr_for_packet_error_rate,
)
from swarm_env.radio.model import RadioModel, RadioState
from swarm_env.radio.noise import background_interference_w, noise_w, thermal_noise_dbm, thermal_noise_w
from swarm_env.radio.obstacles import (
    PairLossCache,
    PyBulletObstacleScene,
    SlabObstacleScene,
    points_in_boxes,
    resolve_obstacle_losses_db,
    segment_box_crossings,
    segment_box_crossings_slab,
    validate_boxes,
)
from swarm_env.radio.params import ChannelParams
from swarm_env.radio.pathloss import (
    distance_gain,
    distance_independent_loss_db,
    log_gain_gradient,
    pairwise_squared_distance_m2,
    path_loss_db,
    reference_path_loss_db,
    squared_distance_m2,
)
from swarm_env.radio.sinr import (
    channel_leakage_matrix,
    check_radio_inputs,
    interference_matrix_w,
    interferer_mask,
    link_coupling_matrix,
    link_interference_w,
    received_power_per_channel_w,
    signal_power_w,
    sinr_from_interference,
    sinr_matrix,
)

__all__ = [
    "MUROTA_HIRADE_TABLE",
    "ChannelParams",
    "GapFit",
    "PairLossCache",
    "PyBulletObstacleScene",
    "RadioModel",
    "RadioState",
    "SlabObstacleScene",
    "background_interference_w",
    "bit_error_probability",
    "capacity_bps",
    "capacity_sinr_derivative",
    "channel_leakage_matrix",
    "check_radio_inputs",
    "distance_gain",
    "distance_independent_loss_db",
    "draw_rician_power_gain",
    "draw_shadowing_db",
    "ebn0_from_sinr",
    "fit_gap",
    "gmsk_goodput_bps",
    "goodput_band",
    "interference_matrix_w",
    "interferer_mask",
    "link_coupling_matrix",
    "link_interference_w",
    "log_gain_gradient",
    "murota_hirade_coefficient",
    "noise_w",
    "packet_error_rate",
    "packet_success_probability",
    "pairwise_squared_distance_m2",
    "path_loss_db",
    "points_in_boxes",
    "received_power_per_channel_w",
    "reference_path_loss_db",
    "resolve_obstacle_losses_db",
    "segment_box_crossings",
    "segment_box_crossings_slab",
    "shannon_capacity_bps",
    "signal_power_w",
    "sinr_for_bit_error_probability",
    "sinr_for_packet_error_rate",
    "sinr_from_interference",
    "sinr_matrix",
    "squared_distance_m2",
    "thermal_noise_dbm",
    "thermal_noise_w",
    "validate_boxes",
]
