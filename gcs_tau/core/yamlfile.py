"""YAML read for the user's files, with errors that name the line and the field.

:func:`parse_yaml` is PyYAML ``safe_load`` with duplicate mapping keys rejected (PyYAML
keeps the last one silently), and returns the composed node tree as well, so that a
validation error found later can name its line (:func:`node_line`). :func:`yaml_error`
turns a syntax error into an :class:`~gcs_tau.core.errors.InputError`; :func:`field_path`
writes a pydantic error location as ``vehicles[2].goal``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import yaml

from gcs_tau.core.errors import InputError


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys (PyYAML keeps the last one silently)."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: dict[Any, yaml.Node] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found duplicate key {key!r} (first at line {seen[key].start_mark.line + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_yaml(text: str, source: str) -> tuple[Any, yaml.Node | None]:
    """``(data, root node)`` of the YAML ``text``; ``InputError`` naming ``source`` and the line on a
    syntax error or a duplicate key. ``root`` is None for an empty document."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as err:
        raise yaml_error(source, err) from None
    return data, root


def yaml_error(source: str, err: yaml.YAMLError) -> InputError:
    """``InputError`` for a YAML syntax error: ``source: YAML syntax error at line L, column C: ...``."""
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    problem = getattr(err, "problem", None) or str(err)
    context = getattr(err, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "unknown line"
    detail = f"{context}: {problem}" if context and problem and context not in problem else problem
    return InputError(f"{source}: YAML syntax error at {where}: {detail}")


def node_line(root: yaml.Node | None, loc: Sequence[Any]) -> int | None:
    """1-based line of the YAML node at path ``loc`` (deepest existing node), if any."""
    node = root
    line = None if node is None else node.start_mark.line + 1
    for part in loc:
        if isinstance(node, yaml.MappingNode):
            nxt = None
            for k, v in node.value:
                if isinstance(k, yaml.ScalarNode) and k.value == str(part):
                    nxt = v
                    line = k.start_mark.line + 1
                    break
            node = nxt
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and 0 <= part < len(node.value):
            node = node.value[part]
            line = node.start_mark.line + 1
        else:
            break
        if node is None:
            break
    return line


def field_path(loc: Sequence[Any]) -> str:
    """``('vehicles', 2, 'goal')`` -> ``vehicles[2].goal``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"
