"""YAML read for the user's files, with errors that name the line and the field, within the input limits.

:func:`parse_yaml` is PyYAML's safe loader with duplicate mapping keys rejected (PyYAML
keeps the last one silently) and the limits of :mod:`gcs_tau.core.limits` checked on the
composed node tree *before* anything is constructed: nesting depth, the number of values
once aliases are expanded (a "billion laughs" anchor bomb is 1 KB of text), no recursive
anchors, integer literals of at most 20 digits. It returns the node tree as well, so that
a validation error found later can name its line (:func:`node_line`). :func:`read_yaml_file`
reads a file with a size limit first. :func:`yaml_error` turns a syntax error into an
:class:`~gcs_tau.core.errors.InputError`; :func:`field_path` writes a pydantic error
location as ``vehicles[2].goal``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from typing import Any

import yaml

from gcs_tau.core.errors import InputError, quoted
from gcs_tau.core.fileio import read_text_file
from gcs_tau.core.limits import MAX_INT_DIGITS, MAX_NESTING, MAX_YAML_NODES


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys (PyYAML keeps the last one silently)
    and integer literals longer than :data:`~gcs_tau.core.limits.MAX_INT_DIGITS` digits."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: dict[Any, yaml.Node] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark, "found a list or mapping as a key", key_node.start_mark
            ) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found duplicate key {quoted(key)} (first at line {seen[key].start_mark.line + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


def _construct_int(loader: _UniqueKeyLoader, node: yaml.ScalarNode) -> int:
    text = str(node.value)
    digits = sum(c.isalnum() for c in text)
    if digits > MAX_INT_DIGITS:
        raise yaml.constructor.ConstructorError(
            None, None, f"found an integer of {digits} digits (at most {MAX_INT_DIGITS})", node.start_mark
        )
    return int(yaml.SafeLoader.construct_yaml_int(loader, node))


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)


def _children(node: yaml.Node) -> Iterator[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            yield k
            yield v
    elif isinstance(node, yaml.SequenceNode):
        yield from node.value


def check_node_tree(root: yaml.Node, source: str) -> None:
    """``InputError`` unless the YAML node tree ``root``, its aliases expanded, is at most
    :data:`MAX_NESTING` deep and :data:`MAX_YAML_NODES` values, without recursive anchors.

    Work and memory are linear in the number of distinct nodes (shared subtrees are
    measured once), so an anchor bomb is refused without being expanded."""
    size: dict[int, int] = {}
    height: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, finished = stack.pop()
        key = id(node)
        if finished:
            on_path.discard(key)
            kids = list(_children(node))
            size[key] = 1 + sum(size[id(c)] for c in kids)
            height[key] = 1 + max((height[id(c)] for c in kids), default=0)
            if height[key] > MAX_NESTING:
                raise InputError(f"{source}: lists/mappings nested more than {MAX_NESTING} deep (line {node.start_mark.line + 1})")
            if size[key] > MAX_YAML_NODES:
                raise InputError(
                    f"{source}: more than {MAX_YAML_NODES} values once its aliases (*name) are expanded "
                    f"(line {node.start_mark.line + 1}); a mission needs far fewer")
            continue
        if key in size:
            continue
        if key in on_path:
            raise InputError(f"{source}: line {node.start_mark.line + 1}: a recursive alias (an anchor used inside itself)")
        on_path.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)


def parse_yaml(text: str, source: str) -> tuple[Any, yaml.Node | None]:
    """``(data, root node)`` of the YAML ``text``; ``InputError`` naming ``source`` and the line on a
    syntax error, a duplicate key or input beyond the limits. ``root`` is None for an empty document."""
    try:
        root = yaml.compose(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as err:
        raise yaml_error(source, err) from None
    except RecursionError:
        raise InputError(f"{source}: lists/mappings nested more than {MAX_NESTING} deep") from None
    if root is None:
        return None, None
    check_node_tree(root, source)
    loader = _UniqueKeyLoader("")
    try:
        data = loader.construct_document(root)
    except yaml.YAMLError as err:
        raise yaml_error(source, err) from None
    finally:
        loader.dispose()
    return data, root


def read_yaml_file(path: str | os.PathLike[str], what: str, max_bytes: int) -> tuple[Any, yaml.Node | None]:
    """``(data, root node)`` of the ``what`` YAML file at ``path`` (size limit, then :func:`parse_yaml`)."""
    return parse_yaml(read_text_file(path, what, max_bytes), str(path))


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
