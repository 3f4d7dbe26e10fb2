"""Headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``):
no websocket library, no driver, no download; the standard library only.  Used by the
browser tests (tests/test_report_browser.py), the report benchmark
(benchmarks/report_html.py) and docs/report.png.

    with Browser() as b:                     # None of chromium/chromium-browser: RuntimeError
        page = b.open("file:///.../report.html", width=1400, height=1000)
        page.wait_for("window.Bokeh && Bokeh.documents.length > 0")
        page.eval("document.title")
        page.screenshot(Path("shot.png"))
        page.console                          # console messages and uncaught exceptions

The protocol: JSON messages separated by NUL bytes, commands on the browser's fd 3, answers
and events on its fd 4 (what puppeteer's pipe transport does).
"""
from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         "--disable-dev-shm-usage", "--disable-extensions", "--mute-audio",
         "--remote-debugging-pipe")


def find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


class CDPError(RuntimeError):
    pass


class Browser:
    """One headless Chromium with a fresh profile; a context manager."""

    def __init__(self, executable: str | None = None, timeout_s: float = 60.0):
        exe = executable or find_chromium()
        if exe is None:
            raise RuntimeError("no chromium found (apt-get install chromium)")
        self.timeout_s = timeout_s
        self._profile = tempfile.mkdtemp(prefix="baroins-chromium-")
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()

        def child():
            os.dup2(to_chrome_r, 3)
            os.dup2(from_chrome_w, 4)

        self.proc = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={self._profile}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=child, pass_fds=(3, 4))
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buf = b""
        self._id = 0
        self._events: list[dict] = []

    # ------------------------------------------------------------------ transport
    def _send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        return self._id

    def _next(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("chromium did not answer in time")
            ready, _, _ = select.select([self._r], [], [], left)
            if ready:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise CDPError("chromium closed its pipe (crashed?)")
                self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout_s: float | None = None) -> dict:
        mid = self._send(method, params, session)
        deadline = time.monotonic() + (timeout_s or self.timeout_s)
        while True:
            m = self._next(deadline)
            if m.get("id") == mid:
                if "error" in m:
                    raise CDPError(f"{method}: {m['error']}")
                return m.get("result", {})
            self._events.append(m)

    def wait_event(self, method: str, session: str | None, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        for i, m in enumerate(self._events):
            if m.get("method") == method and m.get("sessionId") == session:
                return self._events.pop(i)
        while True:
            m = self._next(deadline)
            if m.get("method") == method and m.get("sessionId") == session:
                return m
            self._events.append(m)

    def cpu_seconds(self) -> float:
        """CPU seconds (user + system) the browser and all its processes used so far (Linux
        /proc): a render cost that a loaded machine inflates less than wall time."""
        tick = os.sysconf("SC_CLK_TCK")
        procs = {}
        for d in os.listdir("/proc"):
            if not d.isdigit():
                continue
            try:
                with open(f"/proc/{d}/stat", "rb") as f:
                    rest = f.read().rsplit(b")", 1)[1].split()
            except OSError:
                continue
            procs[int(d)] = (int(rest[1]), int(rest[11]) + int(rest[12]))
        tree, total, grew = {self.proc.pid}, 0, True
        while grew:
            grew = False
            for pid, (ppid, _) in procs.items():
                if ppid in tree and pid not in tree:
                    tree.add(pid)
                    grew = True
        for pid in tree:
            total += procs.get(pid, (0, 0))[1]
        return total / tick

    # ------------------------------------------------------------------ pages
    def open(self, url: str, width: int = 1400, height: int = 1000) -> "Page":
        tid = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        sid = self.call("Target.attachToTarget", {"targetId": tid, "flatten": True})["sessionId"]
        page = Page(self, sid)
        for m in ("Page.enable", "Runtime.enable", "Log.enable", "Network.enable"):
            self.call(m, session=sid)
        self.call("Emulation.setDeviceMetricsOverride", {"width": width, "height": height,
                                                         "deviceScaleFactor": 1, "mobile": False},
                  session=sid)
        page.navigate(url)
        return page

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout_s=5)
        except Exception:              # noqa: BLE001 - it is going away anyway
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._r, self._w):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Page:
    def __init__(self, browser: Browser, session: str):
        self.b = browser
        self.sid = session

    def call(self, method: str, params: dict | None = None, timeout_s: float | None = None):
        return self.b.call(method, params, self.sid, timeout_s)

    def navigate(self, url: str, timeout_s: float = 60.0) -> float:
        """Load url; returns the seconds until its load event."""
        t0 = time.monotonic()
        self.call("Page.navigate", {"url": url})
        self.b.wait_event("Page.loadEventFired", self.sid, timeout_s)
        return time.monotonic() - t0

    def eval(self, expr: str, timeout_s: float | None = None):
        r = self.call("Runtime.evaluate", {"expression": expr, "returnByValue": True,
                                           "awaitPromise": True}, timeout_s)
        if "exceptionDetails" in r:
            raise CDPError(f"{expr[:80]}: {r['exceptionDetails'].get('text')} "
                           f"{r['exceptionDetails'].get('exception', {}).get('description', '')}")
        return r.get("result", {}).get("value")

    def wait_for(self, expr: str, timeout_s: float = 30.0, poll_s: float = 0.02) -> float:
        """Poll the JavaScript expression until it is truthy; the seconds it took."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if self.eval(f"!!({expr})"):
                return time.monotonic() - t0
            time.sleep(poll_s)
        raise TimeoutError(f"{expr} still false after {timeout_s} s")

    def mouse(self, kind: str, x: float, y: float, **kw) -> None:
        """Input.dispatchMouseEvent: kind mousePressed|mouseReleased|mouseMoved|mouseWheel."""
        self.call("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, **kw})

    def screenshot(self, path: Path, full_page: bool = False) -> Path:
        params = {"format": "png"}
        if full_page:
            h = self.eval("Math.ceil(document.documentElement.scrollHeight)")
            w = self.eval("Math.ceil(document.documentElement.scrollWidth)")
            params.update(captureBeyondViewport=True,
                          clip={"x": 0, "y": 0, "width": w, "height": h, "scale": 1})
        data = self.call("Page.captureScreenshot", params)["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)

    @property
    def requests(self) -> list[str]:
        """The URLs the page asked for so far (its own file, scripts, images...)."""
        return [m["params"]["request"]["url"] for m in self.b._events
                if m.get("sessionId") == self.sid and m.get("method") == "Network.requestWillBeSent"]

    @property
    def console(self) -> list[str]:
        """Console messages, uncaught exceptions and log entries seen so far (as text)."""
        out = []
        for m in self.b._events:
            if m.get("sessionId") != self.sid:
                continue
            p = m.get("params", {})
            if m.get("method") == "Runtime.consoleAPICalled":
                out.append(f"console.{p.get('type')}: " + " ".join(
                    str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
            elif m.get("method") == "Runtime.exceptionThrown":
                d = p.get("exceptionDetails", {})
                out.append(f"exception: {d.get('text')} "
                           f"{d.get('exception', {}).get('description', '')}")
            elif m.get("method") == "Log.entryAdded":
                e = p.get("entry", {})
                out.append(f"log.{e.get('level')}: {e.get('text')} {e.get('url', '')}")
        return out
