"""Reading YAML without unbounded alias expansion ("billion laughs").

``yaml.safe_load`` runs no code, but anchors and aliases let a few hundred bytes describe
a tree of billions of nodes: the loader shares the repeated nodes, and whatever walks the
result afterwards (OmegaConf merging a config) expands them. :func:`load_yaml` composes
the document, counts the nodes of its *expanded* tree (memoised over shared nodes, so the
count itself is cheap) and refuses more than :data:`MAX_EXPANDED_NODES`, a recursive
alias, and nesting deeper than :data:`MAX_DEPTH`; only then are Python objects built.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from ..errors import UserError
from .atomic import reason
from .paths import regular_file

MAX_EXPANDED_NODES = 100_000
"""Nodes of the expanded document (a full config has about 300)."""
MAX_YAML_BYTES = 1 << 20
"""Largest YAML file read (1 MiB; configs are a few kB)."""
MAX_DEPTH = 64
"""Deepest nesting of collections (a config is 3 deep); checked before composing, which
recurses."""


def _check_depth(text: str, limit: int) -> None:
    """Raise ValueError when collections nest deeper than ``limit`` (the event parser does
    not recurse, so this is safe on any input)."""
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > limit:
                raise ValueError(f"collections nested more than {limit} deep")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def _expanded_size(root: yaml.Node, limit: int) -> int:
    """Nodes of the tree with every alias expanded; raises ValueError past ``limit``."""
    sizes: dict[int, int] = {}
    active: set[int] = set()

    def size(node: yaml.Node) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in active:
            raise ValueError("a recursive alias")
        active.add(key)
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        else:
            children = []
        total = 1 + sum(size(child) for child in children)
        active.discard(key)
        if total > limit:
            raise ValueError(f"more than {limit} nodes once its aliases are expanded")
        sizes[key] = total
        return total

    return size(root)


def load_yaml_text(text: str, source: str, limit: int = MAX_EXPANDED_NODES) -> object:
    """Parse one YAML document safely (``SafeLoader``), bounded as the module says."""
    loader = yaml.SafeLoader(text)
    try:
        _check_depth(text, MAX_DEPTH)
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_size(node, limit)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise UserError(f"{source}: malformed YAML: {exc}".replace("\n", " ")) from None
    except ValueError as exc:
        raise UserError(f"{source}: refusing the YAML: {exc}") from None
    except RecursionError:
        raise UserError(f"{source}: refusing the YAML: nested too deeply") from None
    finally:
        loader.dispose()


def load_yaml(path: str | Path, what: str = "YAML file") -> object:
    """:func:`load_yaml_text` of a regular file of at most :data:`MAX_YAML_BYTES`."""
    path = regular_file(path, what)
    try:
        with path.open("rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise UserError(f"{path}: cannot read the {what} ({reason(exc)})") from None
    if len(data) > MAX_YAML_BYTES:
        raise UserError(f"{path}: larger than {MAX_YAML_BYTES >> 20} MiB; not a config file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return load_yaml_text(text, str(path))
