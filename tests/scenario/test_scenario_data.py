"""Scenario data: validation errors that name the field, round trips, and the registry."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from swarm_env import scenarios
from swarm_env.errors import ScenarioError
from swarm_env.scenario import Scenario

PAPER = ("toy", "s1", "s2", "s3", "s4", "s5", "s6")


def _toy_dict() -> dict:
    return scenarios.get("toy").to_dict()


def test_registry_has_the_papers_scenarios_with_docstrings():
    assert set(PAPER) <= set(scenarios.names())
    for name in PAPER:
        doc = scenarios.describe(name)
        assert len(doc) > 80, name  # what it stands for and how its geometry was chosen


@pytest.mark.parametrize("name", PAPER)
def test_yaml_and_json_round_trip(name, tmp_path):
    sc = scenarios.get(name)
    assert Scenario.from_yaml(sc.to_yaml()) == sc
    assert Scenario.from_json(sc.to_json()) == sc
    for suffix in (".yaml", ".json"):
        path = tmp_path / f"{name}{suffix}"
        sc.save(path)
        assert Scenario.load(path) == sc


def test_paper_physical_layer():
    for name in PAPER:
        ch = scenarios.get(name).channel
        assert ch.carrier_hz == 2.4e9 and ch.bandwidth_hz == 500e3
        assert ch.samples_per_symbol == 2 and ch.packet_bytes == 1024
        assert ch.raw_bit_rate_bps == 250e3


def test_paper_scenario_shapes():
    for name in ("s1", "s2", "s3"):
        sc = scenarios.get(name)
        assert sc.num_nodes == 8 and len(sc.sessions) == 2
        assert all(n.hold for n in sc.nodes)
    assert scenarios.get("s3").obstacles == ()
    assert scenarios.get("s1").obstacles and scenarios.get("s2").obstacles
    s4 = scenarios.get("s4")
    assert sum(n.role == "ground" for n in s4.nodes) == 2 and sum(n.role == "relay" for n in s4.nodes) == 6
    for name in ("s5", "s6"):
        sc = scenarios.get(name)
        assert sc.bounds.max_m == (15.0, 15.0, 7.0)
        assert sum(n.movable for n in sc.nodes) == 4
        assert all(n.hold for n in sc.nodes if n.role in ("source", "destination"))
    toy = scenarios.get("toy")
    assert [n.id for n in toy.nodes] == ["A", "B", "C", "D", "E"]
    assert {n.id for n in toy.nodes if n.hold} == {"A", "B", "E"}


@pytest.mark.parametrize(
    ("mutate", "field", "allowed"),
    [
        (lambda d: d["nodes"][0].update(role="pilot"), "nodes[0].role", "'source', 'relay', 'destination', 'ground'"),
        (lambda d: d["sessions"][0].update(destination="Z"), "sessions[0].destination", "'A', 'B', 'C', 'D', 'E'"),
        (lambda d: d["nodes"][2].update(position_m=[100.0, 0.0, 3.0]), "nodes[2].position_m", "inside the open_sky"),
        (lambda d: d["nodes"][1].update(p_min_dbm=20.0), "nodes[1].p_min_dbm", "<= p_max_dbm"),
        (lambda d: d["channel"].update(bandwidth_hz=-5e5), "channel.bandwidth_hz", "> 0"),
        (lambda d: d["channel"].update(fading="rayleigh_plus"), "channel.fading", "'none', 'rician'"),
        (lambda d: d["nodes"][3].update(id="A"), "nodes[3].id", "not used by another node"),
        (lambda d: d.update(control_period_s=0), "control_period_s", "> 0"),
        (lambda d: d["bounds"].update(kind="cave"), "bounds.kind", "'room', 'open_sky'"),
        (lambda d: d["nodes"][0].update(colour="red"), "nodes[0].colour", "one of the fields"),
        (lambda d: d["sessions"][1].update(source="C"), "sessions[1].source", "role is one of"),
    ],
)
def test_invalid_scenarios_name_the_field_and_the_allowed_values(mutate, field, allowed):
    data = copy.deepcopy(_toy_dict())
    mutate(data)
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(data)
    message = str(err.value)
    assert message.startswith(field), message
    assert allowed in message, message


def test_unknown_scenario_lists_the_registered_names():
    with pytest.raises(ScenarioError) as err:
        scenarios.get("s99")
    assert "s1" in str(err.value) and "toy" in str(err.value)


def test_user_scenarios_register_from_a_factory_a_scenario_or_a_file(tmp_path):
    base = scenarios.get("toy")
    mine = base.with_changes(name="mine", control_period_s=0.5)
    scenarios.register("mine_obj", mine)
    scenarios.register("mine_fn", lambda: mine)
    path = tmp_path / "mine.yaml"
    mine.save(path)
    scenarios.register("mine_file", path)
    try:
        for key in ("mine_obj", "mine_fn", "mine_file"):
            assert scenarios.get(key) == mine
        with pytest.raises(ScenarioError, match="already registered"):
            scenarios.register("mine_obj", mine)
    finally:
        for key in ("mine_obj", "mine_fn", "mine_file"):
            scenarios.unregister(key)
    assert "mine_obj" not in scenarios.names()


def test_views_are_consistent():
    sc = scenarios.get("s4")
    src, dst = sc.session_endpoints()
    assert list(src) == [0, 0] and list(dst) == [7, 7]
    mins, _maxs, loss = sc.obstacle_arrays()
    assert mins.shape == (2, 3) and loss.tolist() == [30.0, 20.0]
    assert np.allclose(sc.initial_positions_m()[0], [0.0, 0.0, 0.5])
    assert sc.nodes[0].static and not sc.nodes[0].movable
