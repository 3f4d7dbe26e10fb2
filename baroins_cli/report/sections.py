"""Typed result sections: frozen dataclasses whose fields are the keys of a JSON document, in
order (fuse's summary.json, report/fuse_summary.py; fit's ``--json``, report/fit_summary.py),
and the one section both documents have (a parameter estimate).

A field holding :data:`ABSENT` is a key the document leaves out; a field named in
``_inline`` holds a section whose keys stand in this section's table, in its place (a
sub-record the document does not nest: ``calibration``'s optimiser figures).  Every section
also reads as a mapping of its JSON keys, and ``from_json`` reads a document back
(tolerantly).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, fields
from typing import Any, ClassVar, get_args, get_type_hints


class _Absent:
    """The value of a field whose key summary.json leaves out."""

    def __repr__(self) -> str:
        return "ABSENT"


ABSENT: Any = _Absent()


def _plain(v):
    """A section's JSON form: sections to dicts (absent keys left out), containers copied."""
    if isinstance(v, _Section):
        return v.to_dict()
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


class _Section(Mapping):
    """A summary section: a frozen dataclass whose fields are its JSON keys, in order; read
    by attribute, or as a mapping of its keys (the JSON form of each value)."""

    #: field -> section class of the values of a dict field (``calibration.parameters``)
    _values_of: ClassVar[dict] = {}
    #: fields holding a section whose keys are written into this section's table
    _inline: ClassVar[tuple] = ()

    @classmethod
    def from_json(cls, d):
        """The section from its JSON form (summary.json read back: a worker's result, a
        batch manifest), tolerantly: a key it lacks gives None (or stays absent), a value
        that is not a table gives an empty section."""
        d = d if isinstance(d, Mapping) else {}
        hints = get_type_hints(cls)
        kw = {}
        for f in fields(cls):
            if f.name in cls._inline:
                sub = hints[f.name]
                kw[f.name] = (sub.from_json(d) if any(g.name in d for g in fields(sub))
                              else f.default)
                continue
            if f.name not in d:
                kw[f.name] = f.default if f.default is not MISSING else (
                    f.default_factory() if f.default_factory is not MISSING else None)
                continue
            v = d[f.name]
            sub = next((t for t in (hints[f.name], *get_args(hints[f.name]))
                        if isinstance(t, type) and issubclass(t, _Section)), None)
            if sub is not None and v is not None:
                v = sub.from_json(v)
            elif f.name in cls._values_of and isinstance(v, Mapping):
                v = {k: cls._values_of[f.name].from_json(x) for k, x in v.items()}
            kw[f.name] = v
        return cls(**kw)

    def _items(self):
        """(key, value) of the JSON table, in order: an inline section's keys in its place."""
        for f in fields(self):
            v = getattr(self, f.name)
            if v is ABSENT:
                continue
            if f.name in self._inline:
                yield from v._items()
            else:
                yield f.name, v

    def to_dict(self) -> dict:
        return {k: _plain(v) for k, v in self._items()}

    def __getitem__(self, key: str):
        for k, v in self._items():
            if k == key:
                return _plain(v)
        raise KeyError(key)

    def _keys(self) -> list[str]:
        return [k for k, _ in self._items()]

    def __iter__(self):
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())

    __hash__ = None


@dataclass(frozen=True, eq=False)
class CalibratedParam(_Section):
    """One noise parameter estimate (estimate.params.ParamEstimate): fuse's
    ``calibration.parameters``, and with the key it is written to fit's ``parameters``."""

    value: float
    ci95: list | None
    source: str                  # "config" | "identified" | "default (undetermined)"
    determined: bool
    note: str | None
