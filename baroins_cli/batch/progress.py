"""Progress on stderr: a bar on a terminal, one plain line per finished log otherwise (CI)."""
from __future__ import annotations

import sys
import time


class Progress:
    """Reports finished logs.  ``tty=None``: decide from ``stream.isatty()``."""

    def __init__(self, total: int, stream=None, tty: bool | None = None, enabled: bool = True):
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        try:
            self.tty = self.stream.isatty() if tty is None else tty
        except (AttributeError, ValueError):
            self.tty = False
        self.enabled = enabled
        self.done = 0
        self.counts: dict[str, int] = {}
        self.t0 = time.monotonic()

    def _bar(self) -> str:
        width = 30
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(width * frac))
        el = time.monotonic() - self.t0
        eta = (el / self.done * (self.total - self.done)) if self.done else float("nan")
        c = ", ".join(f"{v} {k}" for k, v in sorted(self.counts.items()))
        eta_s = f"eta {eta:4.0f} s" if eta == eta else "eta    ? s"
        return f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} {eta_s}  {c}\033[K"

    def start(self, skipped: int = 0) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write(self._bar())
        else:
            self.stream.write(f"batch: {self.total} logs ({skipped} current, skipped)\n")
        self.stream.flush()

    def update(self, row: dict) -> None:
        self.done += 1
        self.counts[row["status"]] = self.counts.get(row["status"], 0) + 1
        if not self.enabled:
            return
        if self.tty:
            self.stream.write(self._bar())
        else:
            extra = ""
            if row["status"] in ("error", "skipped"):
                extra = f"  {row.get('error')}"
            elif row["status"] == "failed-check":
                extra = f"  {row.get('failed_checks')}"
            elif row.get("rms_fused_m") is not None:
                extra = f"  rms {row['rms_fused_m']:.3f} m"
            dur = row.get("duration_s")
            d = f"{dur:6.2f} s" if dur is not None else "      "
            cached = " (current)" if row.get("cached") else ""
            self.stream.write(terminal_text(f"[{self.done}/{self.total}] {row['status']:<12} "
                                            f"{d}  {row['path']}{cached}{extra}") + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def terminal_text(s: str) -> str:
    """s safe to print: control characters (ESC, newline, ...) and undecodable file-name
    bytes written as escapes (``\\x1b``, ``\\n``, ``\\xff``: io/names.py), so a file name
    cannot move the cursor, recolour the terminal or break a line."""
    from ..io.names import display_text

    return display_text(s)
