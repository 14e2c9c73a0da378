"""Documented subpackages are attributes of their package after a bare import, loaded on first access."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# (package, attribute path used after a bare `import package`)
CASES = [
    ("swarm_env", "wrappers.FlatParallelEnv"),  # the README's example
    ("swarm_env", "flight.guidance"),
    ("swarm_env", "flight.safety"),
    ("swarm_env", "network.mac"),
    ("swarm_env", "environment.animation"),
    ("swarm_env", "messages"),
    ("decomposition", "batch.run_batch"),
    ("experiments", "engines.run_specs"),
    ("experiments", "spec.RunSpec"),
]


def _fresh(code: str) -> dict:
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(("package", "dotted"), CASES)
def test_attribute_access_after_a_bare_import(package, dotted):
    first = dotted.split(".")[0]
    code = f"""
import json, sys
import {package}
before = "{package}.{first}" in sys.modules
obj = {package}.{dotted}
print(json.dumps({{"before": before, "found": obj is not None, "listed": "{first}" in dir({package})}}))
"""
    result = _fresh(code)
    assert result["found"] and result["listed"]
    if (package, first) in (("swarm_env", "wrappers"), ("experiments", "engines")):
        assert not result["before"]  # loaded on access, not by the package import


def test_unknown_attributes_and_private_modules_still_raise():
    import experiments
    import swarm_env

    with pytest.raises(AttributeError, match="has no attribute 'no_such_thing'"):
        swarm_env.no_such_thing  # noqa: B018
    with pytest.raises(AttributeError):
        experiments.__main__  # noqa: B018  (would run the command)
