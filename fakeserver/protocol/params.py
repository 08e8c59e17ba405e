"""server_param, player_param and player_type: values, defaults, and their wire forms.

A parameter set is a frozen value holding one value per known parameter (rcssserver 19's
defaults unless overridden). It formats to the message a client of a given version gets:

* v7: positional values in the fixed order of ``InitSenderCommonV7`` (a few of them derived:
  ``kickable_area``, ``control_radius_width``, half time in cycles, the lcm of the steps);
* v8+: ``(name value)`` pairs, sorted by name, for every parameter registered at or below the
  client's version; strings in double quotes, bools as 0/1, doubles as ``%g``.

Versions below 7 get none of these messages.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from importlib import resources
from types import MappingProxyType

import attrs

from .errors import LocalProtocolError, MessageParseError
from .numbers import format_value

__all__ = [
    "ParamSpec",
    "ServerParams",
    "PlayerParams",
    "PlayerType",
    "SERVER_PARAM_SPECS",
    "PLAYER_PARAM_SPECS",
    "PLAYER_TYPE_KEYS",
    "parse_value",
]


@attrs.frozen
class ParamSpec:
    name: str
    kind: str  # int | float | bool | str
    default: object
    version: int
    named: bool  # sent by name to v8+ clients


def _specs(rows) -> Mapping[str, ParamSpec]:
    return MappingProxyType({r[0]: ParamSpec(*r) for r in rows})


#: rcssserver 19.0.0's parameter tables, package data made by ``data/make_params.py`` from
#: its help output and source and checked against the recorded transcripts; read once
_TABLES = json.loads(resources.files(__package__).joinpath("data/params.json").read_text("utf-8"))
SERVER_PARAM_SPECS: Mapping[str, ParamSpec] = _specs(_TABLES["server_params"])
PLAYER_PARAM_SPECS: Mapping[str, ParamSpec] = _specs(_TABLES["player_params"])
#: (key, first version) of the player_type message, id first.
PLAYER_TYPE_KEYS: tuple[tuple[str, int], ...] = tuple(
    (k, v) for k, v in _TABLES["player_type_keys"]
)

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\Z")


def parse_value(kind: str, text: str) -> object:
    """A parameter value from its wire text, by the parameter's type."""
    if kind == "str":
        if len(text) < 2 or text[0] != '"' or text[-1] != '"':
            raise MessageParseError(f"expected a quoted string, got {text!r}")
        return text[1:-1]
    if not _NUMBER.match(text):
        raise MessageParseError(f"expected a number, got {text!r}")
    if kind == "bool":
        return text not in ("0", "0.0")
    if kind == "int":
        try:
            return int(text)
        except ValueError:
            return int(float(text))
    return float(text)


def _coerce(spec: ParamSpec, value: object) -> object:
    """A value given by a user (or a parser), checked and made the parameter's type."""
    kind = spec.kind
    if kind == "bool":
        if isinstance(value, str):
            low = value.lower()
            if low in ("1", "true", "on"):
                return True
            if low in ("0", "false", "off", ""):
                return False
            raise LocalProtocolError(f"{spec.name}: not a boolean: {value!r}")
        return bool(value)
    if kind == "int":
        if isinstance(value, bool):
            return int(value)
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                raise LocalProtocolError(f"{spec.name}: not an integer: {value!r}") from None
        if not isinstance(value, int):
            raise LocalProtocolError(f"{spec.name}: not an integer: {value!r}")
        return value
    if kind == "float":
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                raise LocalProtocolError(f"{spec.name}: not a number: {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise LocalProtocolError(f"{spec.name}: not a number: {value!r}")
        if not math.isfinite(value):
            raise LocalProtocolError(f"{spec.name}: not finite: {value!r}")
        return float(value)
    if not isinstance(value, str) or '"' in value:
        raise LocalProtocolError(f"{spec.name}: not a string without quotes: {value!r}")
    return value


class _ParamSetMixin:
    """Shared behaviour of :class:`ServerParams` and :class:`PlayerParams`."""

    __slots__ = ()
    SPECS: Mapping[str, ParamSpec]
    INDEX: Mapping[str, int]
    HEAD: str
    V7_FIELDS: tuple[str, ...]

    @classmethod
    def defaults(cls):
        return cls(tuple(s.default for s in cls.SPECS.values()))

    @classmethod
    def from_mapping(cls, values: Mapping[str, object], base=None):
        """``base`` (default: rcssserver's defaults) with ``values`` overridden. Unknown names
        raise LocalProtocolError naming them."""
        base = base if base is not None else cls.defaults()
        unknown = [n for n in values if n not in cls.SPECS]
        if unknown:
            raise LocalProtocolError(f"unknown {cls.HEAD} parameter(s): {', '.join(unknown)}")
        current = dict(zip(cls.SPECS, base.values, strict=True))
        for name, value in values.items():
            current[name] = _coerce(cls.SPECS[name], value)
        return cls(tuple(current.values()))

    def evolve(self, **values):
        return self.from_mapping(values, base=self)

    def __getitem__(self, name: str) -> object:
        return self.values[self.INDEX[name]]

    def get(self, name: str, default=None):
        idx = self.INDEX.get(name)
        return default if idx is None else self.values[idx]

    def as_dict(self) -> dict[str, object]:
        return dict(zip(self.SPECS, self.values, strict=True))

    @classmethod
    def names_sent(cls, version: int) -> tuple[str, ...]:
        """The parameters a message for ``version`` carries (v7: its positional fields; the
        rest of a parsed v7 message's values are only defaults)."""
        if version >= 8:
            return tuple(n for n, s in cls.SPECS.items() if s.named and s.version <= version)
        return tuple(f for f in cls.V7_FIELDS if not f.startswith("=")) + cls.V7_DERIVED_INPUTS

    def sent_names(self, version: int) -> list[str]:
        """The names a client of ``version`` (8+) gets, sorted as rcssserver sorts them."""
        return [n for n, s in self.SPECS.items() if s.named and s.version <= version]

    def format(self, version: int) -> str:
        """The message text (without the NUL) for a client of ``version`` (7+)."""
        if version < 7:
            raise LocalProtocolError(f"version {version} clients get no {self.HEAD}")
        if version == 7:
            values = [format_value(self._v7_value(f)) for f in self.V7_FIELDS]
            return f"({self.HEAD} " + " ".join(values) + ")"
        return self._named(self.sent_names(version))

    def format_monitor(self) -> str:
        """The message a monitor gets: every named parameter, also those no player version
        is sent (``coach_msg_file``, ``max_monitors``)."""
        return self._named([n for n, s in self.SPECS.items() if s.named])

    def _named(self, names) -> str:
        d = self.as_dict()
        body = "".join(f"({n} {format_value(d[n])})" for n in names)
        return f"({self.HEAD} {body})"

    def _v7_value(self, field: str) -> object:
        return self[field]

    @classmethod
    def parse(cls, text: str, version: int, base=None):
        """Parse a message of this kind. Parameters the message does not carry keep their
        value in ``base`` (default: rcssserver's defaults)."""
        base = base if base is not None else cls.defaults()
        prefix = f"({cls.HEAD} "
        if not (text.startswith(prefix) and text.endswith(")")):
            raise MessageParseError(f"not a {cls.HEAD} message: {text[:40]!r}")
        inner = text[len(prefix) : -1]
        values: dict[str, object] = {}
        if version == 7 or not inner.startswith("("):
            tokens = inner.split(" ")
            if len(tokens) != len(cls.V7_FIELDS):
                raise MessageParseError(
                    f"v7 {cls.HEAD} has {len(cls.V7_FIELDS)} values, got {len(tokens)}"
                )
            values = cls._from_v7(tokens)
        else:
            pos = 0
            for m in _PAIR.finditer(inner):
                if m.start() != pos:
                    raise MessageParseError(f"bad {cls.HEAD} near {inner[pos : pos + 30]!r}")
                pos = m.end()
                name, raw = m.group(1), m.group(2)
                spec = cls.SPECS.get(name)
                if spec is None:
                    raise MessageParseError(f"unknown {cls.HEAD} parameter {name!r}")
                values[name] = parse_value(spec.kind, raw)
            if pos != len(inner):
                raise MessageParseError(f"bad {cls.HEAD} near {inner[pos : pos + 30]!r}")
        try:
            return cls.from_mapping(values, base=base)
        except LocalProtocolError as exc:
            raise MessageParseError(str(exc)) from None

    @classmethod
    def _from_v7(cls, tokens: list[str]) -> dict[str, object]:
        values = {}
        for field, raw in zip(cls.V7_FIELDS, tokens, strict=True):
            if field.startswith("="):
                continue
            values[field] = parse_value(cls.SPECS[field].kind, raw)
        return values


_PAIR = re.compile(r'\((\w+) ("[^"]*"|[^()\s"]+)\)')


def _index_of(specs: Mapping[str, ParamSpec]) -> Mapping[str, int]:
    return MappingProxyType({n: i for i, n in enumerate(specs)})


@attrs.frozen
class ServerParams(_ParamSetMixin):
    """Every server parameter of rcssserver 19, by name, in ``SERVER_PARAM_SPECS`` order."""

    values: tuple

    SPECS = SERVER_PARAM_SPECS
    INDEX = _index_of(SERVER_PARAM_SPECS)
    HEAD = "server_param"
    V7_FIELDS = tuple(_TABLES["server_param_v7_fields"])
    #: parameters a v7 message gives through a derived field (half time, sent in cycles)
    V7_DERIVED_INPUTS = ("half_time",)

    def _v7_value(self, field: str) -> object:
        if not field.startswith("="):
            return self[field]
        if field == "=control_radius_width":
            return self["control_radius"] - self["player_size"]
        if field == "=kickable_area":
            return self["player_size"] + self["kickable_margin"] + self["ball_size"]
        if field == "=half_time_cycles":
            return int(self["half_time"] * (1000.0 / self["simulator_step"]) + 0.5)
        if field == "=lcm_step":
            steps = [
                self["simulator_step"],
                self["send_step"],
                self["recv_step"],
                self["sense_body_step"],
                self["send_vi_step"],
                max(self["synch_see_offset"], 1),
                self["synch_offset"] if self["synch_mode"] else 1,
            ]
            return math.lcm(*steps)
        raise LocalProtocolError(f"unknown derived field {field}")

    @classmethod
    def _from_v7(cls, tokens: list[str]) -> dict[str, object]:
        values = super()._from_v7(tokens)
        # v7 sends the half time in cycles; the parameter is in seconds.
        idx = cls.V7_FIELDS.index("=half_time_cycles")
        cycles = float(tokens[idx])
        step = values.get("simulator_step", cls.SPECS["simulator_step"].default)
        values["half_time"] = int(round(cycles * step / 1000.0))
        return values


@attrs.frozen
class PlayerParams(_ParamSetMixin):
    """Every player parameter (``player::``) of rcssserver 19."""

    values: tuple

    SPECS = PLAYER_PARAM_SPECS
    INDEX = _index_of(PLAYER_PARAM_SPECS)
    HEAD = "player_param"
    V7_FIELDS = tuple(_TABLES["player_param_v7_fields"])
    V7_DERIVED_INPUTS = ()


_TYPE_INDEX = MappingProxyType({k: i for i, (k, _v) in enumerate(PLAYER_TYPE_KEYS)})
_DEFAULT_TYPE = tuple(v for _k, v in _TABLES["default_player_type"])


@attrs.frozen
class PlayerType:
    """One heterogeneous player type: ``values`` aligned with ``PLAYER_TYPE_KEYS`` (id first)."""

    values: tuple

    @classmethod
    def default(cls, type_id: int = 0) -> PlayerType:
        """rcssserver 19's default type (the values of type 0), with the given id."""
        return cls((type_id, *_DEFAULT_TYPE[1:]))

    @classmethod
    def from_mapping(cls, values: Mapping[str, object], base: PlayerType | None = None):
        base = base or cls.default()
        current = list(base.values)
        for key, value in values.items():
            idx = _TYPE_INDEX.get(key)
            if idx is None:
                raise LocalProtocolError(f"unknown player_type key {key!r}")
            if key == "id":
                current[idx] = int(value)
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise LocalProtocolError(f"player_type {key}: not a number: {value!r}")
                current[idx] = float(value)
        return cls(tuple(current))

    @property
    def id(self) -> int:
        return self.values[0]

    def __getitem__(self, key: str) -> object:
        return self.values[_TYPE_INDEX[key]]

    def as_dict(self) -> dict[str, object]:
        return {k: v for (k, _ver), v in zip(PLAYER_TYPE_KEYS, self.values, strict=True)}

    def format(self, version: int) -> str:
        if version < 7:
            raise LocalProtocolError(f"version {version} clients get no player_type")
        if version == 7:
            return "(player_type " + " ".join(format_value(v) for v in self.values[:12]) + ")"
        parts = [
            f"({k} {format_value(v)})"
            for (k, ver), v in zip(PLAYER_TYPE_KEYS, self.values, strict=True)
            if ver <= version
        ]
        return "(player_type " + "".join(parts) + ")"

    @classmethod
    def parse(cls, text: str, version: int) -> PlayerType:
        if not (text.startswith("(player_type ") and text.endswith(")")):
            raise MessageParseError(f"not a player_type message: {text[:40]!r}")
        inner = text[len("(player_type ") : -1]
        if not inner.startswith("("):
            tokens = inner.split(" ")
            if len(tokens) != 12:
                raise MessageParseError(f"v7 player_type has 12 values, got {len(tokens)}")
            try:
                values = {"id": int(tokens[0])}
                values.update(
                    {
                        k: float(t)
                        for (k, _v), t in zip(PLAYER_TYPE_KEYS[1:12], tokens[1:], strict=True)
                    }
                )
            except ValueError as exc:
                raise MessageParseError(f"bad v7 player_type: {exc}") from None
            return cls.from_mapping(values)
        values = {}
        pos = 0
        for m in _PAIR.finditer(inner):
            if m.start() != pos:
                raise MessageParseError(f"bad player_type near {inner[pos : pos + 30]!r}")
            pos = m.end()
            key = m.group(1)
            if key not in _TYPE_INDEX:
                raise MessageParseError(f"unknown player_type key {key!r}")
            values[key] = parse_value("int" if key == "id" else "float", m.group(2))
        if pos != len(inner) or "id" not in values:
            raise MessageParseError(f"bad player_type: {inner[:40]!r}")
        return cls.from_mapping(values)
