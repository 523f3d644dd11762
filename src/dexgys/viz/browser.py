"""Headless Chromium, driven over the DevTools protocol: a page's screenshot and the errors it logged.

Used by the viewer's browser test and to make the docs' screenshots. Chromium is Debian's package
(`apt-get install chromium`); WebGL runs on SwiftShader (software), so no GPU is needed. The protocol is spoken
over a WebSocket to 127.0.0.1 only (the `websockets` package, already a dependency of viser and MuJoCo).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

from dexgys.errors import DexgysError

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
# Messages Chromium's software GL writes to the console while rendering: performance notes, not page errors.
BENIGN = ("GPU stall due to ReadPixels", "GL Driver Message", "THREE.Clock: This module has been deprecated")


class BrowserError(DexgysError, RuntimeError):
    """No Chromium could be found or started, or it did not answer over the DevTools protocol."""


@dataclass
class PageCapture:
    """A page's screenshot (PNG bytes) and what it reported: errors, warnings and console lines."""

    png: bytes
    errors: list[str] = field(default_factory=list)
    console: list[str] = field(default_factory=list)


def find_chromium() -> str | None:
    """The path of a Chromium (or Chrome) executable: $DEXGYS_CHROMIUM, else the first on PATH; None if none."""
    own = os.environ.get("DEXGYS_CHROMIUM")
    if own:
        return own if Path(own).is_file() else None
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def _wait_port(profile: Path, proc: subprocess.Popen, timeout: float) -> int:
    """The DevTools port Chromium writes to its profile folder once it listens."""
    marker = profile / "DevToolsActivePort"
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise BrowserError(f"chromium exited with code {proc.returncode} before it listened")
        if marker.is_file():
            first = marker.read_text().splitlines()[:1]
            if first and first[0].strip().isdigit():
                return int(first[0])
        time.sleep(0.1)
    raise BrowserError(f"chromium did not open its DevTools port within {timeout:.0f} s")


class _Session:
    """One DevTools WebSocket session to a page target: numbered commands, events kept as they come."""

    def __init__(self, url: str) -> None:
        from websockets.sync.client import connect  # local: only the browser test's DevTools client needs it

        self.ws = connect(url, max_size=None, open_timeout=30)
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, timeout: float = 60.0, **params: object) -> dict:
        """Send one command and wait for its answer (events that arrive meanwhile are kept)."""
        self.next_id += 1
        mine = self.next_id
        self.ws.send(json.dumps({"id": mine, "method": method, "params": params}))
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise BrowserError(f"chromium did not answer {method} within {timeout:.0f} s")
            msg = json.loads(self.ws.recv(timeout=left))
            if msg.get("id") == mine:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error'].get('message', msg['error'])}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def pump(self, seconds: float) -> None:
        """Collect events for `seconds` (the page renders meanwhile)."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                msg = json.loads(self.ws.recv(timeout=left))
            except TimeoutError:
                return
            if "method" in msg:
                self.events.append(msg)

    def close(self) -> None:
        """Close the WebSocket."""
        self.ws.close()


def _describe(events: list[dict]) -> tuple[list[str], list[str]]:
    """(errors, console lines) from the page's Runtime and Log events."""
    errors, console = [], []
    for ev in events:
        method, p = ev.get("method"), ev.get("params", {})
        if method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            text = d.get("exception", {}).get("description") or d.get("text", "exception")
            errors.append(f"uncaught: {text}")
        elif method == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            console.append(f"{p.get('type')}: {text}")
            if p.get("type") in ("error", "assert") and not any(b in text for b in BENIGN):
                errors.append(f"console.{p.get('type')}: {text}")
        elif method == "Log.entryAdded":
            e = p.get("entry", {})
            text = f"{e.get('source')}: {e.get('text')} {e.get('url', '')}".strip()
            console.append(f"log {e.get('level')}: {text}")
            if e.get("level") == "error" and not any(b in text for b in BENIGN):
                errors.append(f"log: {text}")
    return errors, console


def capture(
    url: str,
    width: int = 1280,
    height: int = 800,
    wait: float = 8.0,
    executable: str | None = None,
    timeout: float = 60.0,
    script: str | None = None,
) -> PageCapture:
    """Open `url` in headless Chromium, let it run `wait` seconds, and return its screenshot and logged errors.

    `script` (JavaScript) runs in the page just before the screenshot (e.g. to close a notification).
    """
    exe = executable or find_chromium()
    if exe is None:
        raise BrowserError(
            "no chromium found (install Debian's package: apt-get install chromium, or set "
            "DEXGYS_CHROMIUM to the executable)"
        )
    with tempfile.TemporaryDirectory(prefix="dexgys-chromium-") as tmp:
        profile = Path(tmp)
        args = [
            exe,
            "--headless=new",
            "--no-sandbox",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-dev-shm-usage",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--hide-scrollbars",
            "--mute-audio",
            f"--user-data-dir={profile}",
            "--remote-debugging-port=0",
            "--remote-debugging-address=127.0.0.1",
            f"--window-size={int(width)},{int(height)}",
            "about:blank",
        ]
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            port = _wait_port(profile, proc, timeout)
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=timeout) as r:
                targets = json.loads(r.read())
            pages = [t for t in targets if t.get("type") == "page"]
            if not pages:
                raise BrowserError("chromium opened no page target")
            s = _Session(pages[0]["webSocketDebuggerUrl"])
            try:
                for domain in ("Page", "Runtime", "Log"):
                    s.call(f"{domain}.enable")
                s.call(
                    "Emulation.setDeviceMetricsOverride",
                    width=int(width),
                    height=int(height),
                    deviceScaleFactor=1,
                    mobile=False,
                )
                s.call("Page.navigate", url=url)
                s.pump(wait)
                if script:
                    s.call("Runtime.evaluate", expression=script, awaitPromise=True)
                    s.pump(0.5)
                shot = s.call("Page.captureScreenshot", format="png", timeout=timeout)
            finally:
                s.close()
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    errors, console = _describe(s.events)
    return PageCapture(png=base64.b64decode(shot["data"]), errors=errors, console=console)
