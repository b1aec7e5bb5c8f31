"""Reading YAML config files the same strict way everywhere: a missing path, a folder, a file
that is not UTF-8 text, a syntax error and a duplicated key are each a :class:`ConfigError`
naming the file (a duplicated key would otherwise silently keep the last value)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .law.params import ConfigError


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping."""


def _mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    seen: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(None, None, f"unhashable key {key!r}", key_node.start_mark)
        if key in seen:
            raise _Duplicate(key, key_node.start_mark.line + 1)
        seen[key] = True
    return loader.construct_mapping(node, deep=deep)


class _Duplicate(Exception):
    def __init__(self, key, line: int):
        super().__init__(key, line)
        self.key, self.line = key, line


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def parse_yaml(text: str, source: str) -> Any:
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except _Duplicate as exc:
        raise ConfigError(f"{source}: {exc.key}", f"is given twice (line {exc.line})",
                          "keep one of them") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ConfigError(source, f"is not valid YAML{where}", "fix the YAML syntax") from None


def read_yaml(path: str | Path, what: str = "a YAML file") -> Any:
    """Load ``path``; every way it can't be read is a one-line :class:`ConfigError`."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(str(path), "is a folder, not a file", f"give the path of {what}")
    if not p.is_file():
        raise ConfigError(str(path), "no such file", f"give the path of {what}")
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), f"is not UTF-8 text (byte {exc.start})", f"give {what} saved as UTF-8") from None
    except OSError as exc:
        raise ConfigError(str(path), f"cannot be read: {exc.strerror or exc}", "check its permissions") from None
    return parse_yaml(text, str(path))
