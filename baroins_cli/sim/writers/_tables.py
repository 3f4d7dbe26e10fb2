"""The writers' message and topic tables, data files beside this module.

``dataflash_messages.txt`` (DataFlash rows like ArduPilot's LogStructure) and ``ulog_topics.txt``
(ULog format definitions) share one layout: ``[name]`` starts a section, a line whose first
character is ``#`` is a comment, a line that begins with white space continues the line above.
"""
from __future__ import annotations

from importlib import resources


def read_sections(filename: str) -> dict[str, list[str]]:
    """The logical lines of each section of the table file ``filename``, in file order
    (comments and blank lines dropped, continuation lines joined with a space)."""
    text = resources.files(__package__).joinpath(filename).read_text(encoding="utf-8")
    sections: dict[str, list[str]] = {}
    lines = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("[") and line.endswith("]"):
            lines = sections.setdefault(line[1:-1], [])
        elif lines is None:
            raise ValueError(f"{filename}: {line!r} stands before the first [section]")
        elif raw[0].isspace() and lines:
            lines[-1] += " " + line
        else:
            lines.append(line)
    return sections
