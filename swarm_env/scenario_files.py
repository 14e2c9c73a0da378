"""Reading scenario documents (YAML or JSON text) so that every mistake is one line with its place.

A syntax error becomes a `ScenarioError` that names the line and column and what the parser
expected; a bad field, found later by the scenario's validation, is pointed back at the line that
holds it (the field path ``nodes[0].role`` is followed through the YAML node graph; JSON is read
as YAML for the lines, since every JSON document the scenarios use is valid YAML). The file name,
when there is one, leads the message: ``my.yaml:7: nodes[0].role: got 'pilot'; allowed: ...``.
"""

from __future__ import annotations

import json
import re
from typing import Any

import yaml

from swarm_env.errors import ScenarioError

FORMATS = ("yaml", "json")
_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def parse_document(text: str, fmt: str, source: str | None = None) -> Any:
    """The data of a YAML or JSON document; a syntax error raises `ScenarioError` naming line and column."""
    if fmt not in FORMATS:
        raise ScenarioError(f"format: got {fmt!r}; allowed: {', '.join(FORMATS)}")
    try:
        return json.loads(text) if fmt == "json" else yaml.safe_load(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{_place(source, exc.lineno, exc.colno)}not valid JSON: {exc.msg}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = _place(source, mark.line + 1, mark.column + 1) if mark else _place(source)
        context = f" ({exc.context})" if exc.context else ""
        raise ScenarioError(f"{where}not valid YAML: {exc.problem}{context}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{_place(source)}not valid YAML: {exc}") from None


def located(error: ScenarioError, text: str, source: str | None = None) -> ScenarioError:
    """``error`` (a bad field of the document ``text``) with the source and the field's line in front."""
    line = field_line(text, error.field) if error.field else None
    return ScenarioError(f"{_place(source, line)}{error}", field=error.field)


def field_line(text: str, field: str) -> int | None:
    """The 1-based line of ``field`` (``nodes[0].role``, ``scenario.extra``) in the document, if found.

    Where the path runs out (a missing field), the line of the deepest part that exists.
    """
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return None
    if node is None:
        return None
    line = node.start_mark.line + 1
    tokens = [key if key else int(index) for key, index in _TOKEN.findall(field)]
    if tokens and tokens[0] == "scenario" and not _child(node, "scenario"):
        tokens = tokens[1:]  # "scenario.<key>": the document's top level
    for token in tokens:
        found = _child(node, token)
        if found is None:
            break
        mark, node = found
        line = mark.line + 1
    return line


def _child(node: yaml.Node, token: str | int) -> tuple[Any, yaml.Node] | None:
    """(mark of the entry, its value node) for a mapping key or a sequence index."""
    if isinstance(node, yaml.MappingNode) and isinstance(token, str):
        for key, value in node.value:
            if isinstance(key, yaml.ScalarNode) and key.value == token:
                return key.start_mark, value
    if isinstance(node, yaml.SequenceNode) and isinstance(token, int) and token < len(node.value):
        item = node.value[token]
        return item.start_mark, item
    return None


def _place(source: str | None, line: int | None = None, column: int | None = None) -> str:
    """``file:line:column: `` (``line 3, column 5: `` without a file), of the parts that are known."""
    if source is None:
        text = ", ".join(p for p in (f"line {line}" if line else "", f"column {column}" if column else "") if p)
        return f"{text}: " if text else ""
    return ":".join([source, *(str(v) for v in (line, column) if v)]) + ": "
