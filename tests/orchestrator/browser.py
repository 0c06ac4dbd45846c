"""Open an HTML file in headless Chromium over the DevTools protocol (tornado's websocket
client): the images' load state, the console errors and a screenshot of the page."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--window-size=1200,900"]

_IMAGES = """JSON.stringify(Array.from(document.images).map(img => ({
    src: img.getAttribute('src').slice(0, 40), complete: img.complete,
    width: img.naturalWidth, height: img.naturalHeight})))"""


def chromium() -> str | None:
    """The Chromium executable, or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class PageReport:
    """What the browser saw: every ``<img>``, every console error, the screenshot."""

    images: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    screenshot: bytes = b""
    title: str = ""

    @property
    def broken(self) -> list:
        return [img for img in self.images if not (img["complete"] and img["width"] > 0)]


def open_page(path, timeout: float = 60.0) -> PageReport:
    """Load ``path`` (file) in a fresh headless Chromium and report on it."""
    from tornado.ioloop import IOLoop

    exe = chromium()
    if exe is None:
        raise RuntimeError("chromium is not installed")
    with tempfile.TemporaryDirectory(prefix="swdelay-chromium-",
                                     ignore_cleanup_errors=True) as profile:
        # its own session, so that the browser's helper processes end with it
        proc = subprocess.Popen([exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                                 "--remote-debugging-port=0", "about:blank"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        try:
            url = _devtools_url(proc)
            return IOLoop.current().run_sync(
                lambda: _inspect(url, Path(path).resolve().as_uri(), timeout),
                timeout=timeout)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


def _devtools_url(proc) -> str:
    for line in proc.stderr:
        match = re.search(r"DevTools listening on (ws://\S+)", line)
        if match:
            return match.group(1)
    raise RuntimeError("chromium exited without opening the DevTools port")


async def _inspect(browser_url: str, page_url: str, timeout: float) -> PageReport:
    import asyncio

    from tornado.websocket import websocket_connect

    ws = await websocket_connect(browser_url, max_message_size=256 * 2**20)
    report, pending, counter = PageReport(), {}, [0]
    loaded = asyncio.Event()

    async def send(method, params=None, session=None):
        counter[0] += 1
        msg = {"id": counter[0], "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        fut = asyncio.get_running_loop().create_future()
        pending[counter[0]] = fut
        await ws.write_message(json.dumps(msg))
        return await asyncio.wait_for(fut, timeout)

    async def reader():
        while True:
            raw = await ws.read_message()
            if raw is None:
                return
            msg = json.loads(raw)
            if "id" in msg and msg["id"] in pending:
                fut = pending.pop(msg["id"])
                if "error" in msg:
                    fut.set_exception(RuntimeError(str(msg["error"])))
                else:
                    fut.set_result(msg.get("result", {}))
                continue
            method, params = msg.get("method"), msg.get("params", {})
            if method == "Page.loadEventFired":
                loaded.set()
            elif method == "Runtime.exceptionThrown":
                report.errors.append(params["exceptionDetails"].get("text", "exception"))
            elif method == "Runtime.consoleAPICalled" and params.get("type") == "error":
                report.errors.append(" ".join(str(a.get("value", a.get("description")))
                                              for a in params.get("args", [])))
            elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
                report.errors.append(params["entry"].get("text", ""))

    task = asyncio.ensure_future(reader())
    target = await send("Target.createTarget", {"url": "about:blank"})
    attached = await send("Target.attachToTarget", {"targetId": target["targetId"],
                                                    "flatten": True})
    session = attached["sessionId"]
    for domain in ("Page", "Runtime", "Log"):
        await send(f"{domain}.enable", session=session)
    await send("Page.navigate", {"url": page_url}, session)
    await asyncio.wait_for(loaded.wait(), timeout)
    result = await send("Runtime.evaluate", {"expression": _IMAGES, "returnByValue": True},
                        session)
    report.images = json.loads(result["result"]["value"])
    title = await send("Runtime.evaluate", {"expression": "document.title",
                                            "returnByValue": True}, session)
    report.title = title["result"]["value"]
    shot = await send("Page.captureScreenshot", {"format": "png",
                                                 "captureBeyondViewport": False}, session)
    report.screenshot = base64.b64decode(shot["data"])
    task.cancel()
    ws.close()
    return report
