"""File names as text: a name is bytes to the operating system (Python gives the bytes that
are not UTF-8 as lone surrogates, PEP 383), but every file baroins writes is UTF-8 text (CSV,
JSON, TOML, JUnit XML, HTML) and a terminal runs control characters.  So a name is written
as :func:`display_path` gives it, the way ``ls -b`` shows it: each byte that is not UTF-8 as
``\\xNN``, each control character (CR, LF, tab, escape, DEL, C1) as ``\\r``, ``\\n``, ``\\t``
or ``\\xNN``, a backslash as two.  The text is printable, one line, unambiguous, and the
same in every output.  The error handler ``"baroins.escape"`` does the same for any stray
surrogate a text file meets (``open(..., errors="baroins.escape")``): no write fails.
"""
from __future__ import annotations

import codecs
import os
import re

_NAMED = {"\r": "\\r", "\n": "\\n", "\t": "\\t"}
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\ud800-\udfff]")


def _one(m: re.Match) -> str:
    c = m.group(0)
    if c in _NAMED:
        return _NAMED[c]
    o = ord(c)
    if 0xDC80 <= o <= 0xDCFF:                 # a byte that was not UTF-8 (surrogateescape)
        return f"\\x{o - 0xDC00:02x}"
    if o >= 0xD800:                           # any other lone surrogate
        return f"\\u{o:04x}"
    return f"\\x{o:02x}"


def display_text(s: str) -> str:
    """Text with control characters and lone surrogates escaped (module docstring)."""
    return _CONTROL.sub(_one, s)


def display_path(p) -> str:
    """A path (str, bytes or os.PathLike) as printable one-line text (module docstring)."""
    p = os.fspath(p)
    return display_text(os.fsdecode(p) if isinstance(p, bytes) else p)


def _escape(err: UnicodeError):
    if not isinstance(err, UnicodeEncodeError):
        raise err
    bad = err.object[err.start:err.end]
    return "".join(_one(re.match(r"(?s).", c)) for c in bad), err.end


codecs.register_error("baroins.escape", _escape)
ERRORS = "baroins.escape"
