"""Drive headless Chromium over the Chrome DevTools Protocol (CDP) for the report's browser test.

The standard library has no websocket client, so this module carries the few lines of RFC 6455
the protocol needs (client frames masked, text frames, continuation, ping/pong, close).  Chromium
is started with ``--remote-debugging-port=0``; it writes the port it chose to
``<user-data-dir>/DevToolsActivePort``.  Only 127.0.0.1 is ever contacted.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["CHROMIUM", "PageLoad", "chromium_available", "load_page"]

CHROMIUM = "/usr/bin/chromium"

_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
          "--disable-background-networking", "--disable-component-update", "--disable-sync",
          "--disable-default-apps", "--disable-extensions", "--mute-audio",
          "--remote-debugging-port=0", "--remote-debugging-address=127.0.0.1"]


def chromium_available() -> bool:
    return os.access(CHROMIUM, os.X_OK)


@dataclass
class PageLoad:
    """What happened while a page loaded: console messages, exceptions, log entries, DOM facts."""

    console: list[dict[str, Any]] = field(default_factory=list)  # {type, text}
    exceptions: list[str] = field(default_factory=list)
    log: list[dict[str, Any]] = field(default_factory=list)  # {level, source, text, url}
    dom: dict[str, Any] = field(default_factory=dict)
    screenshot: bytes = b""

    @property
    def errors(self) -> list[str]:
        """Console errors/warnings, uncaught exceptions, and error-level log entries."""
        out = [f"console.{c['type']}: {c['text']}" for c in self.console
               if c["type"] in ("error", "assert", "warning")]
        out += [f"exception: {e}" for e in self.exceptions]
        out += [f"log {e['level']} ({e['source']}): {e['text']} {e.get('url', '')}"
                for e in self.log if e["level"] in ("error", "warning")]
        return out


class _WebSocket:
    def __init__(self, url: str, timeout: float):
        assert url.startswith("ws://")
        hostport, _, path = url[5:].partition("/")
        host, _, port = hostport.partition(":")
        self.sock = socket.create_connection((host, int(port)), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET /{path} HTTP/1.1\r\nHost: {hostport}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                           "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("websocket handshake: connection closed")
            head += chunk
        status, _, rest = head.partition(b"\r\n\r\n")
        if b" 101 " not in status.split(b"\r\n", 1)[0]:
            raise ConnectionError(f"websocket handshake refused: {status[:200]!r}")
        self.buf = rest

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise ConnectionError("websocket closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _send_frame(self, opcode: int, payload: bytes) -> None:
        head = bytes([0x80 | opcode])
        n = len(payload)
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + masked)

    def send(self, text: str) -> None:
        self._send_frame(0x1, text.encode())

    def recv(self) -> str:
        parts = []
        while True:
            b0, b1 = self._read(2)
            opcode, fin = b0 & 0x0F, b0 & 0x80
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            mask = self._read(4) if b1 & 0x80 else None
            data = self._read(n)
            if mask:
                data = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
            if opcode == 0x9:  # ping
                self._send_frame(0xA, data)
                continue
            if opcode == 0x8:
                raise ConnectionError("websocket closed by Chromium")
            if opcode in (0x0, 0x1, 0x2):
                parts.append(data)
                if fin:
                    return b"".join(parts).decode()

    def close(self) -> None:
        try:
            self._send_frame(0x8, b"")
        except OSError:
            pass
        self.sock.close()


class _Cdp:
    def __init__(self, ws: _WebSocket, load: PageLoad):
        self.ws, self.load, self.next_id = ws, load, 0
        self.events: list[str] = []

    def _event(self, msg: dict[str, Any]) -> None:
        method, p = msg.get("method"), msg.get("params", {})
        self.events.append(method)
        if method == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            self.load.console.append({"type": p.get("type"), "text": text})
        elif method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            self.load.exceptions.append(d.get("exception", {}).get("description") or d.get("text"))
        elif method == "Log.entryAdded":
            e = p.get("entry", {})
            self.load.log.append({k: e.get(k) for k in ("level", "source", "text", "url")})

    def call(self, method: str, params: dict[str, Any] | None = None, timeout: float = 60) -> Any:
        self.next_id += 1
        me = self.next_id
        self.ws.send(json.dumps({"id": me, "method": method, "params": params or {}}))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == me:
                if "error" in msg:
                    raise RuntimeError(f"CDP {method}: {msg['error']}")
                return msg.get("result", {})
            self._event(msg)
        raise TimeoutError(f"CDP {method}: no answer in {timeout} s")

    def wait_for(self, method: str, timeout: float = 60) -> None:
        if method in self.events:
            return
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = json.loads(self.ws.recv())
            self._event(msg)
            if msg.get("method") == method:
                return
        raise TimeoutError(f"CDP: no {method} in {timeout} s")


def _port(user_data: Path, proc: subprocess.Popen, timeout: float) -> int:
    f = user_data / "DevToolsActivePort"
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if f.is_file():
            lines = f.read_text().split()
            if lines:
                return int(lines[0])
        if proc.poll() is not None:
            raise RuntimeError(f"chromium exited with status {proc.returncode} before listening")
        time.sleep(0.05)
    raise TimeoutError("chromium wrote no DevToolsActivePort")


_DOM_FACTS = """JSON.stringify({
  ready: document.body.getAttribute("data-report-ready"),
  figureCount: Number(document.body.getAttribute("data-figure-count")),
  svgCount: Number(document.body.getAttribute("data-svg-count")),
  figures: Array.from(document.querySelectorAll("figure[id]")).map(function (f) {
    var s = f.querySelector("svg"); var r = (s || f).getBoundingClientRect();
    return {id: f.id, svg: !!s, width: r.width, height: r.height}; }),
  title: document.title,
  width: document.documentElement.scrollWidth,
  height: document.documentElement.scrollHeight
})"""


def load_page(path: str | Path, *, width: int = 1400, max_height: int = 16000,
              timeout: float = 60) -> PageLoad:
    """Open ``path`` in headless Chromium; collect console, exceptions, DOM facts, a screenshot.

    The screenshot is of the whole page (up to ``max_height`` pixels) at ``width`` CSS pixels.
    """
    url = Path(path).resolve().as_uri()
    load = PageLoad()
    user_data = Path(tempfile.mkdtemp(prefix="pfsm-chromium-"))
    proc = subprocess.Popen([CHROMIUM, *_FLAGS, f"--user-data-dir={user_data}", "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port = _port(user_data, proc, timeout)
        ws_url = None
        end = time.monotonic() + timeout
        while ws_url is None and time.monotonic() < end:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                pages = [t for t in json.load(r) if t.get("type") == "page"]
            if pages:
                ws_url = pages[0]["webSocketDebuggerUrl"]
            else:
                time.sleep(0.05)
        if ws_url is None:
            raise TimeoutError("chromium opened no page")
        ws = _WebSocket(ws_url, timeout)
        try:
            cdp = _Cdp(ws, load)
            for domain in ("Runtime", "Log", "Page"):
                cdp.call(f"{domain}.enable")
            cdp.call("Emulation.setDeviceMetricsOverride",
                     {"width": width, "height": 1000, "deviceScaleFactor": 1, "mobile": False})
            cdp.events.clear()
            cdp.call("Page.navigate", {"url": url})
            cdp.wait_for("Page.loadEventFired", timeout)
            facts = cdp.call("Runtime.evaluate", {"expression": _DOM_FACTS, "returnByValue": True})
            load.dom = json.loads(facts["result"]["value"])
            height = int(min(max(load.dom.get("height", 1000), 1), max_height))
            shot = cdp.call("Page.captureScreenshot", {
                "format": "png", "captureBeyondViewport": True,
                "clip": {"x": 0, "y": 0, "width": width, "height": height, "scale": 1}}, timeout)
            load.screenshot = base64.b64decode(shot["data"])
            try:
                cdp.call("Browser.close", timeout=5)
            except (ConnectionError, TimeoutError, OSError, RuntimeError):
                pass
        finally:
            ws.close()
    finally:
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.terminate()  # our own child only
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
        shutil.rmtree(user_data, ignore_errors=True)
    return load
