"""The scenario's MAC name and channel plan: validation with errors that name the field, and YAML round trips."""

from __future__ import annotations

import pytest

from swarm_env import scenarios
from swarm_env.errors import ScenarioError
from swarm_env.radio.params import ChannelParams
from swarm_env.scenario import Scenario, SubBandPlan


def _with_channel(**channel):
    base = scenarios.get("s3")
    return base.with_changes(channel=ChannelParams(**{**base.channel.to_dict(), **channel}))


def test_an_unknown_mac_names_the_field_and_the_allowed_models():
    with pytest.raises(ScenarioError, match=r"channel\.mac: got 'csma'; allowed: 'fdm', 'random_access'"):
        _with_channel(mac="csma")


def test_two_pinned_in_links_of_one_receiver_on_one_sub_band_are_refused():
    base = scenarios.get("s3")
    plan = SubBandPlan(pinned=(("S1", "R1", 1), ("S2", "R1", 1)))
    with pytest.raises(ScenarioError, match=r"sub_band_plan\.pinned\[1\]\.sub_band: got 1; .*S1 -> R1 already uses it"):
        base.with_changes(sub_band_plan=plan)


def test_a_sub_band_out_of_range_is_refused():
    base = scenarios.get("s3")
    k = base.channel.num_channels
    expected = rf"sub_band_plan\.pinned\[0\]\.sub_band: got {k}; allowed: an integer in 0 .. {k - 1}"
    with pytest.raises(ScenarioError, match=expected):
        base.with_changes(sub_band_plan=SubBandPlan(pinned=(("S1", "R1", k),)))


def test_unknown_nodes_and_rules_are_refused():
    base = scenarios.get("s3")
    with pytest.raises(ScenarioError, match=r"sub_band_plan\.pinned\[0\]\.transmitter: got 'X'"):
        base.with_changes(sub_band_plan=SubBandPlan(pinned=(("X", "R1", 0),)))
    with pytest.raises(ScenarioError, match=r"sub_band_plan\.rule: got 'random'; allowed: 'hop_index'"):
        base.with_changes(sub_band_plan=SubBandPlan(rule="random"))


def test_the_plan_and_the_mac_round_trip_through_yaml():
    sc = _with_channel(mac="random_access").with_changes(sub_band_plan=SubBandPlan(pinned=(("S1", "R1", 2),)))
    back = Scenario.from_yaml(sc.to_yaml())
    assert back.channel.mac == "random_access"
    assert back.sub_band_plan.pinned == (("S1", "R1", 2),)
    assert back.pinned_sub_bands() == {(sc.index_of("S1"), sc.index_of("R1")): 2}
