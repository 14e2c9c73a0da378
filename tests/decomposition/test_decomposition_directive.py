"""Directive validation (every problem listed, field and allowed values) and YAML round trips."""

from __future__ import annotations

import pytest

from decomposition.directive import LAYERS, OBJECTIVE_TEMPLATES, Directive, DirectiveError
from swarm_env import scenarios
from swarm_env.errors import ScenarioError


@pytest.fixture(scope="module")
def toy():
    return scenarios.get("toy")


def _problems(directive: Directive, scenario) -> list[str]:
    with pytest.raises(DirectiveError) as info:
        directive.validate(scenario)
    return list(info.value.problems)


def test_toy_directive_is_valid(toy):
    d = Directive("min_power", ["motion", "physical", "network"], constraints={"min_sinr_db": 10.0},
                  hold=["A", "B", "E"], fixed_next_hop={"C": "E"})
    assert d.validate(toy) is d


def test_unknown_objective_names_templates(toy):
    (msg,) = _problems(Directive("max_throughput_please"), toy)
    assert msg.startswith("objective:")
    assert "max_throughput_please" in msg
    for name in OBJECTIVE_TEMPLATES:
        assert name in msg


def test_layer_typo_names_field_and_layers(toy):
    (msg,) = _problems(Directive("min_power", ["physcal", "network"], constraints={"min_sinr_db": 5}), toy)
    assert msg.startswith("layers[0]: got 'physcal'")
    for layer in LAYERS:
        assert repr(layer) in msg


def test_every_problem_is_reported_at_once(toy):
    d = Directive(
        "min_power", ["motion", "physical", "netwrk"],
        constraints={"min_sinr_db": 5, "p_min_dbm": 5.0, "p_max_dbm": -3.0, "min_rate_bps": -1.0, "max_hops": 3,
                     "nodes": {"Z": {"max_speed_mps": 1.0}}},
        hold=["A", "Q"], fixed_next_hop={"C": "C", "X": "E", "D": "Y"})
    problems = _problems(d, toy)
    fields = [p.split(":")[0] for p in problems]
    assert "layers[2]" in fields
    assert "constraints.max_hops" in fields
    assert "constraints.p_min_dbm" in fields
    assert "constraints.min_rate_bps" in fields
    assert "constraints.nodes.Z" in fields
    assert "hold[1]" in fields
    assert fields.count("fixed_next_hop.C") == 1
    assert "fixed_next_hop.X" in fields
    assert "fixed_next_hop.D" in fields
    text = "\n".join(problems)
    assert "a value <= p_max_dbm (-3.0)" in text
    assert "a node other than the node itself" in text
    assert "'A', 'B', 'C', 'D', 'E'" in text  # allowed node ids listed
    assert "min_sinr_db" in next(p for p in problems if p.startswith("constraints.max_hops"))


def test_directive_error_is_a_scenario_error(toy):
    with pytest.raises(ScenarioError):
        Directive(layers=["radio"]).validate(toy)


def test_custom_objective_known_symbols_pass(toy):
    Directive("maximize: Sum(log(r[s]), s) - 0.01*Sum(p[i], i)", ["physical", "transport"]).validate(toy)


def test_custom_objective_unknown_symbol_is_named(toy):
    (msg,) = _problems(Directive("minimize: Sum(p[i] * zeta[i], i)", ["physical"]), toy)
    assert "zeta" in msg
    assert "'p'" in msg and "'gamma'" in msg and "'Sum'" in msg


def test_custom_objective_rejects_attribute_access(toy):
    (msg,) = _problems(Directive("p.__class__", ["physical"]), toy)
    assert msg.startswith("objective:")


def test_yaml_round_trip(tmp_path):
    d = Directive("min_power", ["motion", "physical", "network"],
                  constraints={"min_sinr_db": 10.0, "geofence_min_m": [0, 0, 1], "geofence_max_m": [10, 10, 5],
                               "nodes": {"C": {"max_speed_mps": 0.5}}},
                  hold=["A", "B", "E"], fixed_next_hop={"C": "E"})
    assert Directive.from_yaml(d.to_yaml()) == d
    path = tmp_path / "directive.yaml"
    d.save(path)
    assert Directive.load(path) == d
    assert Directive.load(path).constraint("max_speed_mps", "C") == 0.5


def test_from_dict_unknown_key():
    with pytest.raises(DirectiveError) as info:
        Directive.from_dict({"objective": "min_power", "layer": ["physical"]})
    assert "directive.layer" in str(info.value)
    assert "layers" in str(info.value)


def test_bounds_that_clash_with_the_scenario(toy):
    problems = _problems(Directive("min_power", ["physical"], constraints={
        "min_sinr_db": 5, "p_min_dbm": 15.0, "min_rate_bps": 1e9}), toy)
    text = "\n".join(problems)
    assert "constraints.p_min_dbm: got 15.0; allowed: a value <= node A's p_max_dbm (10.0)" in text
    assert "constraints.min_rate_bps: got 1000000000.0" in text and "max_rate_bps" in text
    (msg,) = _problems(Directive("min_power", ["physical"], constraints={
        "min_sinr_db": 5, "nodes": {"C": {"p_max_dbm": -30.0}}}), toy)
    assert msg == "constraints.nodes.C.p_max_dbm: got -30.0; allowed: a value >= node C's p_min_dbm (-20.0)"


def test_min_power_needs_the_minimum_sinr(toy):
    (msg,) = _problems(Directive("min_power", ["physical"]), toy)
    assert msg.startswith("constraints.min_sinr_db: got '<missing>'")


def test_compiling_one_directive_for_one_scenario_twice_gives_the_same_program():
    """Every node of a swarm compiles its directive at reset: the program is built once per
    (scenario object, directive, seed) and shared; any difference compiles anew."""
    import swarm_env
    from decomposition.compile import clear_symbolic_caches, compile_directive
    from decomposition.directive import Directive

    sc = swarm_env.scenarios.get("s3")
    d = Directive(objective="max_log_rate", layers=("physical", "transport"))
    first = compile_directive(d, sc)
    assert compile_directive(Directive(objective="max_log_rate", layers=("physical", "transport")), sc) is first
    assert compile_directive(d, sc, seed=1) is not first
    assert compile_directive(Directive(objective="max_log_rate", layers=("physical", "network", "transport")),
                             sc) is not first
    assert compile_directive(d, sc.with_changes(name="s3b")) is not first  # another scenario object
    clear_symbolic_caches()
    assert compile_directive(d, sc) is not first
