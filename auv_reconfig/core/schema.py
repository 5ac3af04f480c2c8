"""Typed reading of YAML mappings with errors that name the file, the field and the value.

Every loader in auv_reconfig reads through a ``Fields`` view so that a bad
vehicle, mission or configuration file fails with one clear sentence, e.g.
``config/vehicles/rsm.yaml: mass: must be > 0, got -3.0``.
"""

import builtins
import math
import re
from collections.abc import Collection
from pathlib import Path
from typing import Any, NoReturn

import yaml

from .files import YAML_LIMIT, FileRefused, read_bytes


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or out of range."""

    def __init__(self, source: str | Path, field: str, message: str, value: object = None,
                 has_value: bool = False):
        self.source = str(source)
        self.field = field
        self.value = value
        where = f"{self.source}: " if self.source else ""
        got = f", got {value!r}" if has_value else ""
        head = f"{field}: " if field else ""
        super().__init__(f"{where}{head}{message}{got}")


_MISSING = object()


class _Loader(yaml.SafeLoader):
    """SafeLoader that refuses a key written twice and reads 1e-3 and 1.0e12 as numbers.

    YAML 1.1 (PyYAML) takes ``1e-3`` (no dot) and ``1.0e12`` (no exponent sign) for
    strings; people mean numbers, as YAML 1.2 reads them.
    """


_FLOAT = re.compile(r"""^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$""")
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def _construct_mapping(loader, node, deep=False):
    keys = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in keys:
            raise yaml.constructor.ConstructorError(
                None, None, f"the key {key!r} is written twice (lines "
                f"{keys[key] + 1} and {key_node.start_mark.line + 1})", key_node.start_mark)
        keys[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_yaml(text: str, source: str | Path = "") -> Any:
    """YAML text -> data with this project's rules (duplicates refused, 1e-3 a number)."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or ""
        why = f": {problem}" if "twice" in problem else ""
        raise ConfigError(source, "file", f"is not valid YAML{at}{why}") from None


def read_text_file(path: str | Path, what: str = "YAML file", limit: int = YAML_LIMIT) -> str:
    """The UTF-8 text of ``path``, read through ``files.read_bytes``; ConfigError names it.

    A regular file of at most ``limit`` bytes (``files.YAML_LIMIT``), not binary,
    valid UTF-8.
    """
    path = Path(path)
    try:
        raw = read_bytes(path, limit, what)
    except FileRefused as exc:
        raise ConfigError(path, "file", exc.why) from None
    if b"\x00" in raw[:8192]:
        raise ConfigError(path, "file", f"is a binary file, not {what.removesuffix(' file')} text")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(path, "file", f"is not UTF-8 text (byte 0x{raw[exc.start]:02x} at "
                          f"offset {exc.start})") from None


def load_yaml(path: str | Path) -> dict[Any, Any]:
    """Read a YAML file whose top level is a mapping; errors name the file.

    Every YAML input of the project (vehicle, mission, study, configuration, plan)
    is read here: a regular file of at most ``files.YAML_LIMIT`` bytes, UTF-8 text.
    """
    path = Path(path)
    text = read_text_file(path)
    data = parse_yaml(text, path)
    if not isinstance(data, dict):
        raise ConfigError(path, "file", "top level must be a mapping", type(data).__name__, True)
    return data


class Fields:
    """A view of one YAML mapping that knows where it sits (file and dotted path)."""

    # Annotations after the methods str, float and int name the builtins builtins.str etc.:
    # in this class body those names are the methods.

    def __init__(self, data: object, source: str | Path = "", prefix: str = ""):
        if not isinstance(data, dict):
            raise ConfigError(source, prefix or "file", "must be a mapping", data, True)
        self.data = data
        self.source = str(source)
        self.prefix = prefix

    def name(self, key: object) -> str:
        """Dotted field name of ``key`` inside this mapping."""
        return f"{self.prefix}.{key}" if self.prefix else str(key)

    def error(self, key: object, message: str, value: object = _MISSING) -> ConfigError:
        """A ConfigError for ``key``; pass ``value`` to quote it."""
        return ConfigError(self.source, self.name(key), message, None if value is _MISSING
                           else value, value is not _MISSING)

    def has(self, key: str) -> bool:
        """True when ``key`` is present."""
        return key in self.data

    def raw(self, key: str, default: object = _MISSING) -> Any:
        """The value at ``key``; missing without default raises."""
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise self.error(key, "is required")
        return default

    def sub(self, key: str, default: object = _MISSING) -> "Fields":
        """The mapping at ``key`` as a Fields view."""
        value = self.raw(key, {} if default is not _MISSING else _MISSING)
        if not isinstance(value, dict):
            raise self.error(key, "must be a mapping", value)
        return Fields(value, self.source, self.name(key))

    def items(self, key: str, default: object = _MISSING) -> list["Fields"]:
        """The list of mappings at ``key`` as Fields views."""
        value = self.raw(key, default)
        if not isinstance(value, list):
            raise self.error(key, "must be a list", value)
        return [Fields(v, self.source, f"{self.name(key)}[{i}]") if isinstance(v, dict)
                else _raise(self.error(f"{key}[{i}]", "must be a mapping", v))
                for i, v in enumerate(value)]

    def str(self, key: str, default: object = _MISSING,
            choices: Collection[str] | None = None) -> str:
        """A string field, optionally one of ``choices``."""
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, "must be a string", value)
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}", value)
        return value

    def float(self, key: builtins.str, default: object = _MISSING, lo: float | None = None,
              hi: float | None = None, lo_open: bool = False) -> float:
        """A finite number, with optional bounds (``lo_open`` makes ``lo`` strict)."""
        value = self.raw(key, default)
        return check_float(value, self.source, self.name(key), lo, hi, lo_open)

    def int(self, key: builtins.str, default: object = _MISSING,
            lo: builtins.float | None = None, hi: builtins.float | None = None) -> builtins.int:
        """An integer field with optional bounds (``1e3`` and ``64.0`` mean 1000 and 64)."""
        value = self.raw(key, default)
        return check_int(value, self.source, self.name(key), lo, hi)

    def vector(self, key: builtins.str, n: builtins.int, default: object = _MISSING,
               lo: builtins.float | None = None, hi: builtins.float | None = None
               ) -> tuple[builtins.float, ...]:
        """A list of ``n`` finite numbers (tuple of floats)."""
        value = self.raw(key, default)
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise self.error(key, f"must be a list of {n} numbers", value)
        return tuple(check_float(v, self.source, f"{self.name(key)}[{i}]", lo, hi)
                     for i, v in enumerate(value))

    def reject_unknown(self, allowed: Collection[builtins.str]) -> None:
        """Raise on keys not in ``allowed``: a misspelt field must not be silently ignored."""
        for key in self.data:
            if key not in allowed:
                known = ", ".join(sorted(allowed))
                raise self.error(key, f"is not a known field (known: {known})")


def _raise(exc: Exception) -> NoReturn:
    raise exc


def check_float(value: object, source: str | Path, field: str, lo: float | None = None,
                hi: float | None = None, lo_open: bool = False) -> float:
    """Validate one number; bools and strings are refused."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(source, field, "must be a number", value, True)
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(source, field, "must be finite", value, True)
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise ConfigError(source, field, f"must be {'>' if lo_open else '>='} {lo}", value, True)
    if hi is not None and value > hi:
        raise ConfigError(source, field, f"must be <= {hi}", value, True)
    return value


def check_int(value: object, source: str | Path, field: str, lo: float | None = None,
              hi: float | None = None) -> int:
    """Validate one integer; a float with an integral value (``1e3``) is taken as one."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(source, field, "must be an integer", value, True)
    if lo is not None and value < lo:
        raise ConfigError(source, field, f"must be >= {lo}", value, True)
    if hi is not None and value > hi:
        raise ConfigError(source, field, f"must be <= {hi}", value, True)
    return value
