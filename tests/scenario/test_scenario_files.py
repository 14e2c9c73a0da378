"""A bad scenario file is one ScenarioError line naming the file, the line and the field; repr is short."""

from __future__ import annotations

import json

import pytest
import yaml

from swarm_env import scenarios
from swarm_env.errors import ScenarioError
from swarm_env.scenario import ROLES, Scenario

MALFORMED = "name: broken\nnodes: [a, b\n  - c: d\n"


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and "Traceback" not in text
    return text


def test_malformed_yaml_names_the_file_line_and_column(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text(MALFORMED)
    with pytest.raises(ScenarioError) as exc:
        Scenario.load(path)
    text = _one_line(exc)
    assert text.startswith(f"{path}:3:") and "not valid YAML" in text
    with pytest.raises(ScenarioError, match=r"^line 3, column \d+: not valid YAML"):
        Scenario.from_yaml(MALFORMED)


def test_malformed_json_names_the_line(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "name": "x",\n  "nodes": [,]\n}\n')
    with pytest.raises(ScenarioError) as exc:
        Scenario.load(path)
    assert _one_line(exc).startswith(f"{path}:3:") and "not valid JSON" in str(exc.value)


def test_bad_role_names_the_file_the_line_the_field_and_the_roles(tmp_path):
    data = scenarios.get("s1").to_dict()
    data["nodes"][2]["role"] = "pilot"
    path = tmp_path / "bad_role.yaml"
    text = yaml.safe_dump(data, sort_keys=False)
    path.write_text(text)
    role_line = [i for i, line in enumerate(text.splitlines(), 1) if "pilot" in line]
    with pytest.raises(ScenarioError) as exc:
        Scenario.load(path)
    message = _one_line(exc)
    assert message.startswith(f"{path}:{role_line[0]}: nodes[2].role: got 'pilot'; allowed:")
    assert all(repr(role) in message for role in ROLES)
    assert exc.value.field == "nodes[2].role"


def test_bad_field_in_json_is_located_too(tmp_path):
    data = scenarios.get("toy").to_dict()
    data["sessions"][0]["source"] = "nobody"
    path = tmp_path / "bad_source.json"
    text = json.dumps(data, indent=2)
    path.write_text(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if '"nobody"' in row)
    with pytest.raises(ScenarioError, match=rf"^{path}:{line}: sessions\[0\]\.source: got 'nobody'; allowed: "):
        Scenario.load(path)


def test_unknown_and_missing_fields_and_an_empty_file(tmp_path):
    data = scenarios.get("toy").to_dict()
    data["colour"] = "blue"
    path = tmp_path / "extra.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ScenarioError, match=r"extra\.yaml:\d+: scenario\.colour: got 'blue'; allowed: one of the"):
        Scenario.load(path)
    del data["colour"], data["sessions"]
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ScenarioError, match=r"scenario\.sessions: got '<missing>'; allowed: a value"):
        Scenario.load(path)
    path.write_text("")
    with pytest.raises(ScenarioError, match=r"extra\.yaml: scenario: got None; allowed: a mapping"):
        Scenario.load(path)


def test_an_unreadable_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match=r"missing\.yaml: cannot read the scenario file .*; allowed: a readable"):
        Scenario.load(tmp_path / "missing.yaml")


def test_good_files_still_round_trip(tmp_path):
    sc = scenarios.get("s4")
    for name in ("s4.yaml", "s4.json"):
        sc.save(tmp_path / name)
        assert Scenario.load(tmp_path / name) == sc


def test_repr_is_one_short_line_with_the_name_and_the_counts():
    big = scenarios.swarm(500)
    text = repr(big)
    assert len(text) < 300 and "\n" not in text  # the dataclass repr was ~83 kB
    assert "'swarm500'" in text and "500 nodes" in text and f"{len(big.sessions)} sessions" in text
    assert "0 obstacles" in text and "open_sky" in text and "GHz" in text
    s1 = repr(scenarios.get("s1"))
    assert "'s1'" in s1 and "2 obstacles" in s1 and "(20, 15, 4)" in s1 and "2 source" in s1
    assert str(big) == text
