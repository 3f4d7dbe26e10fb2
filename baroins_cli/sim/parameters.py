"""The simulator's parameters as data: ``parameters.toml`` read into :data:`PARAMETERS`.

One :class:`Parameter` per flat keyword of ``SimParams``, in the order of ``simulate --help``:
its group, type, default, option, unit, plain bounds and help.  ``simulator.py`` makes the
fields of SimParams and of its groups from it (:func:`parameter_fields`) and checks the
bounds; ``commands/simulate.py`` makes its options from it.  Light on purpose (no numpy): the
command line reads it to build ``simulate --help``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: a parameter's type -> the annotation of its field
_ANNOTATIONS = {"float": "float", "int": "int", "flag": "bool", "choice": "str",
                "triple": "tuple", "list": "tuple"}


@dataclass(frozen=True)
class Parameter:
    """One simulator parameter (the keys of ``parameters.toml``, described at its top)."""

    keyword: str
    group: str
    kind: str
    default: object
    help: str
    flag: str | None = None
    unit: str = ""
    choices: tuple = ()
    non_negative: bool = False
    range: tuple | None = None
    default_text: str | None = None
    zero_means: str | None = None
    #: profile -> its own value, where it is not ``default`` (the default profile's)
    profiles: dict = field(default_factory=dict)

    @property
    def annotation(self) -> str:
        """The type of its dataclass field."""
        kind = _ANNOTATIONS[self.kind]
        return kind if self.default is not None else f"{kind} | None"

    def option_help(self) -> str:
        """The help of its ``simulate`` option: the help, then (but for a flag) the default in
        brackets: ``default_text``, or each profile's value (``copter 200, paper 100``), or the
        default itself (``0: none`` with ``zero_means``)."""
        shown = self.default_text
        if shown is None and self.profiles:
            own = {PARAMETERS["profile"].default: self.default, **self.profiles}
            shown = ", ".join(f"{name} {format_value(v)}" for name, v in own.items())
        if shown is None and self.kind != "flag" and self.default is not None:
            shown = format_value(self.default)
            if self.zero_means is not None:
                shown = f"{shown}: {self.zero_means}"
        return f"{self.help} [{shown}]." if shown else f"{self.help}."


def format_value(value) -> str:
    """A default as the help writes it: 0.05, 1,0.5 (a list), direct (a choice)."""
    if isinstance(value, str):
        return value
    if isinstance(value, tuple):
        return ",".join(f"{x:g}" for x in value)
    return f"{value:g}"


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _coerce(keyword: str, kind: str, value, choices: tuple):
    """The table's default as its field holds it (a TOML integer as a float, an array as a
    tuple of floats); ValueError for one that is not of its type."""
    if value is None or (kind == "flag" and isinstance(value, bool)) or (
            kind == "choice" and value in choices):
        return value
    if kind == "float" and _is_number(value):
        return float(value)
    if kind == "int" and isinstance(value, int) and not isinstance(value, bool):
        return value
    if (kind in ("triple", "list") and isinstance(value, list) and value
            and all(_is_number(x) for x in value) and (kind == "list" or len(value) == 3)):
        return tuple(float(x) for x in value)
    raise ValueError(f"parameters.toml: {keyword}: default {value!r} is not a {kind}")


def _parameter(keyword: str, entry: dict) -> Parameter:
    entry = dict(entry)
    unknown = set(entry) - {"group", "type", "default", "flag", "unit", "non_negative", "range",
                            "help", "choices", "default_text", "zero_means", "profiles"}
    if unknown or entry.get("type") not in _ANNOTATIONS:
        raise ValueError(f"parameters.toml: {keyword}: unknown keys {sorted(unknown)} or type "
                         f"{entry.get('type')!r}")
    kind = entry.pop("type")
    choices = tuple(entry.pop("choices", ()))
    if (kind == "choice") != bool(choices):
        raise ValueError(f"parameters.toml: {keyword}: choices go with type choice, and only")
    bounds = entry.pop("range", None)
    if bounds is not None and not (len(bounds) == 2 and entry.get("flag")):
        raise ValueError(f"parameters.toml: {keyword}: range is [lo, hi] and needs a flag")
    profiles = {name: _coerce(keyword, kind, v, choices)
                for name, v in entry.pop("profiles", {}).items()}
    return Parameter(keyword=keyword, kind=kind, choices=choices, profiles=profiles,
                     default=_coerce(keyword, kind, entry.pop("default", None), choices),
                     range=None if bounds is None else tuple(float(x) for x in bounds), **entry)


def _load() -> dict[str, Parameter]:
    text = resources.files(__package__).joinpath("parameters.toml").read_text(encoding="utf-8")
    table = {k: _parameter(k, v) for k, v in tomllib.loads(text).items()}
    for p in table.values():
        unknown = set(p.profiles) - set(table["profile"].choices)
        if unknown:
            raise ValueError(f"parameters.toml: {p.keyword}: no profile {sorted(unknown)}")
    return table


#: flat keyword -> its Parameter, in the order of ``simulate --help``
PARAMETERS: dict[str, Parameter] = _load()


def parameter_fields(group: str, prefix: str = ""):
    """Class decorator: the table's parameters of ``group`` (flat keyword = ``prefix`` + the
    field's name) become the class's first fields, with their defaults, and the class a frozen
    dataclass.  The class keeps its own fields, methods and properties; ``PARAMETERS`` holds
    field name -> Parameter, ``GROUP`` and ``PREFIX`` the group and prefix."""
    table = {}
    for p in PARAMETERS.values():
        if p.group == group:
            if not p.keyword.startswith(prefix):
                raise ValueError(f"parameters.toml: {p.keyword} of group {group!r} does not "
                                 f"start with its prefix {prefix!r}")
            table[p.keyword[len(prefix):]] = p

    def make(cls):
        own = cls.__dict__.get("__annotations__", {})
        cls.__annotations__ = {**{name: p.annotation for name, p in table.items()}, **own}
        for name, p in table.items():
            setattr(cls, name, p.default)
        cls.PARAMETERS, cls.GROUP, cls.PREFIX = table, group, prefix
        return dataclass(frozen=True)(cls)

    return make
