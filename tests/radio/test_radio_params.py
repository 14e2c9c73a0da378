"""Bad channel parameters and inputs are rejected with the field's name."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_env.errors import ActionError, ScenarioError
from swarm_env.radio import ChannelParams, RadioModel

NO_BOXES = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("carrier_hz", 0.0),
        ("bandwidth_hz", -5e5),
        ("bandwidth_hz", math.inf),
        ("samples_per_symbol", 0),
        ("samples_per_symbol", 2.5),
        ("packet_bytes", 0),
        ("path_loss_exponent", -1.0),
        ("reference_distance_m", 0.0),
        ("extra_attenuation_db", math.nan),
        ("obstacle_loss_db", math.inf),
        ("noise_figure_db", -3.0),
        ("background_interference_dbm", math.nan),
        ("shadowing_sigma_db", -1.0),
        ("fading", "rayleigh"),
        ("rician_k_db", math.nan),
        ("gmsk_bt", 0.0),
        ("implementation_loss_db", math.nan),
        ("capacity_bandwidth_hz", 0.0),
        ("num_channels", 0),
        ("adjacent_channel_leakage", 1.5),
        ("interferers", "some"),
    ],
)
def test_bad_channel_params_name_the_field(field: str, value: object) -> None:
    params = ChannelParams(**{field: value})
    with pytest.raises(ScenarioError, match=rf"channel\.{field}"):
        RadioModel(params, *NO_BOXES)


def test_bad_evaluate_inputs_name_the_field() -> None:
    with RadioModel(ChannelParams(num_channels=2), *NO_BOXES) as model:
        model.reset(3, np.random.default_rng(0))
        pos = np.array([[0.0, 0, 0], [5.0, 0, 0], [0, 5.0, 0]])
        ok_power = np.full(3, 1e-3)
        on = np.ones(3, dtype=bool)
        with pytest.raises(ActionError, match=r"channel\[2\]"):
            model.evaluate(pos, ok_power, on, np.array([0, 1, 2]))
        with pytest.raises(ActionError, match=r"tx_power_w\[0\]"):
            model.evaluate(pos, np.array([math.nan, 1e-3, 1e-3]), on, np.zeros(3, int))
        with pytest.raises(ActionError, match="transmitting"):
            model.evaluate(pos, ok_power, np.ones(2, bool), np.zeros(3, int))
        with pytest.raises(ValueError, match="positions_m"):
            model.evaluate(pos[:2], ok_power, on, np.zeros(3, int))


def test_model_must_be_reset_first() -> None:
    with RadioModel(ChannelParams(), *NO_BOXES) as model, pytest.raises(RuntimeError, match="reset"):
        model.gain(np.zeros((2, 3)))
