"""The keys of a YAML document, repeated ones included.

PyYAML keeps the last of a repeated key without a word, and rcl's parameters-file parser does too (it
merges a repeated section and lets a parameter's last value win). So a scenario file refuses a repeated
key, and the node names a parameter that a file sets twice, instead of silently using one of the values.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, NamedTuple

import yaml

MERGE_TAG = "tag:yaml.org,2002:merge"
# libyaml's parser where PyYAML has it (8x faster on the scenario corpus, and it caps nesting depth),
# the same safe construction either way
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class Key(NamedTuple):
    """One key of one mapping: its path from the document's root, where it is, and whether its value is a leaf
    (anything but a mapping)."""

    path: tuple[str, ...]
    line: int  # 1-based
    leaf: bool


def load(text: str) -> tuple[Any, list[Key]]:
    """The document's data (as yaml.safe_load gives it) and every key of its mappings in document order.

    The keys are read before the data is constructed, because constructing merges `<<` keys into the
    mappings. A node reached again through an alias is not walked again (an alias repeats its anchor's
    keys, and a recursive or exponential alias must not loop). Raises yaml.YAMLError as safe_load does."""
    loader = SAFE_LOADER(text)
    try:
        node = loader.get_single_node()
        keys = list(_walk(node, (), set())) if node is not None else []
        data = loader.construct_document(node) if node is not None else None
    finally:
        loader.dispose()
    return data, keys


def _walk(node: yaml.Node, path: tuple[str, ...], seen: set[int]) -> Iterator[Key]:
    if id(node) in seen:
        return
    seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            if key_node.tag == MERGE_TAG:  # '<<': overriding what it merges is its purpose
                continue
            key = (*path, str(key_node.value) if isinstance(key_node, yaml.ScalarNode) else "?")
            yield Key(key, key_node.start_mark.line + 1, not isinstance(value_node, yaml.MappingNode))
            yield from _walk(value_node, key, seen)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            yield from _walk(item, (*path, f"[{i}]"), seen)


def dotted(path: tuple[str, ...]) -> str:
    """A key's path as one writes it: plan.points[1].t."""
    return "".join(part if part.startswith("[") or not i else f".{part}" for i, part in enumerate(path))


def lines(earlier: Key, again: Key) -> str:
    return f"line {again.line}" if earlier.line == again.line else f"lines {earlier.line} and {again.line}"


def first_repeated(keys: list[Key]) -> tuple[Key, Key] | None:
    """The first key that repeats one before it in the same mapping (the earlier one, the repeat), or None."""
    first: dict[tuple[str, ...], Key] = {}
    for key in keys:
        if key.path in first:
            return first[key.path], key
        first[key.path] = key
    return None
