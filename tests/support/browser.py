"""A small headless-Chromium driver for the browser tests, over the DevTools protocol.

Only the standard library: Chromium is started with ``--remote-debugging-pipe`` and we speak the
protocol's JSON messages (each ended by a NUL byte) on file descriptors 3 (to Chromium) and 4
(from Chromium). Unlike ``chromium --screenshot``, this lets a test wait for what the page is
doing (Meshcat talks to its server over a websocket, which ``--virtual-time-budget`` does not
wait for) and take several screenshots in one browser.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

EXECUTABLE = "chromium"

#: Headless, offline (no background networking, updates or sync), and WebGL on SwiftShader, the
#: CPU renderer: with --disable-gpu Chromium only falls back to it silently with a deprecation
#: warning, so opt in explicitly.
FLAGS = [
    "--headless",
    "--no-sandbox",  # we may run as root
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--hide-scrollbars",
    "--mute-audio",
]


#: Run as ``python -c _TRAMPOLINE READ_FD WRITE_FD chromium args...``: makes READ_FD fd 3 and
#: WRITE_FD fd 4 (where --remote-debugging-pipe wants them), then becomes Chromium.
_TRAMPOLINE = """
import os, sys
r, w = os.dup(int(sys.argv[1])), os.dup(int(sys.argv[2]))  # off 3 and 4 first
for fd, target in ((r, 3), (w, 4)):
    os.dup2(fd, target)
    os.set_inheritable(target, True)  # dup2 onto itself keeps the dup's non-inheritable flag
os.execv(sys.argv[3], sys.argv[3:])
"""


class BrowserError(RuntimeError):
    pass


def find_chromium() -> str | None:
    return shutil.which(EXECUTABLE)


class Browser:
    """One headless Chromium with one page (tab), ``width`` x ``height`` CSS pixels."""

    #: How long a command or a wait may take [s]. Generous: Chromium rasterises WebGL on the
    #: CPU here, and on a machine whose cores are busy with other work a 1280 x 800 screenshot
    #: took over 20 s. A passing test returns as soon as the page answers, whatever this is.
    DEFAULT_TIMEOUT = 60.0

    def __init__(self, width: int = 800, height: int = 600, executable: str | None = None,
                 timeout: float = DEFAULT_TIMEOUT):
        executable = executable or find_chromium()
        if executable is None:
            raise BrowserError(f"'{EXECUTABLE}' is not on PATH")
        self.timeout = timeout
        self.errors: list[str] = []  # JavaScript exceptions and console errors of the page
        self._next_id = 0
        self._buffer = b""
        self._profile = tempfile.TemporaryDirectory(prefix="chromium-profile-")
        self._log = tempfile.TemporaryFile()
        to_chromium_r, self._to_chromium = os.pipe()
        self._from_chromium, from_chromium_w = os.pipe()
        # The protocol pipe must be fds 3 and 4 in Chromium: a tiny Python moves them there
        # and execs Chromium (no preexec_fn: running Python in a child forked from a process with
        # C++ threads, such as Meshcat's server, is unsafe; and sh cannot name fds above 9).
        args = [*FLAGS, f"--user-data-dir={self._profile.name}", f"--window-size={width},{height}",
                "--remote-debugging-pipe", "about:blank"]
        try:
            try:
                self._process = subprocess.Popen(
                    [sys.executable, "-I", "-c", _TRAMPOLINE, str(to_chromium_r),
                     str(from_chromium_w), executable, *args],
                    pass_fds=(to_chromium_r, from_chromium_w), stdin=subprocess.DEVNULL,
                    stdout=self._log, stderr=self._log, start_new_session=True)
            finally:
                os.close(to_chromium_r)
                os.close(from_chromium_w)
            targets = self._call("Target.getTargets")["targetInfos"]
            page = next((t for t in targets if t["type"] == "page"), None)
            target_id = (page["targetId"] if page else
                         self._call("Target.createTarget", url="about:blank")["targetId"])
            self._session = self._call("Target.attachToTarget", targetId=target_id,
                                       flatten=True)["sessionId"]
            self.call("Page.enable")
            self.call("Runtime.enable")
            self.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                      deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.close()
            raise

    # --- the protocol ------------------------------------------------------------------------

    def _send(self, message: dict) -> None:
        data = json.dumps(message).encode() + b"\0"
        try:
            while data:
                data = data[os.write(self._to_chromium, data):]
        except BrokenPipeError:
            raise BrowserError("Chromium exited" + self._log_tail()) from None

    def _receive(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([self._from_chromium], [], [], remaining)[0]:
                raise BrowserError("Chromium did not answer in time" + self._log_tail())
            chunk = os.read(self._from_chromium, 1 << 20)
            if not chunk:
                raise BrowserError("Chromium exited" + self._log_tail())
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def _call(self, method: str, session: str | None = None, **params) -> dict:
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        self._send(message)
        deadline = time.monotonic() + self.timeout
        while True:
            reply = self._receive(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self._event(reply)

    def _event(self, event: dict) -> None:
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.exceptionThrown":
            details = params["exceptionDetails"]
            self.errors.append(details.get("exception", {}).get("description")
                               or details.get("text", "exception"))
        elif method == "Runtime.consoleAPICalled" and params.get("type") == "error":
            self.errors.append(" ".join(str(a.get("value", a.get("description", "")))
                                        for a in params.get("args", [])))

    def call(self, method: str, **params) -> dict:
        """Sends one command to the page and returns its result."""
        return self._call(method, self._session, **params)

    # --- what tests use ----------------------------------------------------------------------

    def navigate(self, url: str) -> None:
        result = self.call("Page.navigate", url=url)
        if result.get("errorText"):
            raise BrowserError(f"opening {url}: {result['errorText']}")

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (awaited if it is a promise)."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                           awaitPromise=True)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            raise BrowserError(f"{expression}: "
                               + (details.get("exception", {}).get("description")
                                  or details.get("text", "")))
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout: float | None = None, what: str = ""):
        """Polls a JavaScript expression until it is truthy and returns its value."""
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            try:
                value = self.evaluate(expression)
            except BrowserError:
                value = None  # e.g. during navigation, or before the page defined its globals
            if value:
                return value
            if time.monotonic() > deadline:
                raise BrowserError(f"timed out waiting for {what or expression}; page errors: "
                                   f"{self.errors}")
            time.sleep(0.1)

    def screenshot_png(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def still_screenshot(self, path: Path | None = None, redraw: str | None = None,
                         interval: float = 0.3, timeout: float | None = None) -> np.ndarray:
        """A screenshot once the page has stopped changing (two in a row alike), as BGR.

        ``redraw``, if given, is JavaScript run before each screenshot to make the page draw
        itself again: Meshcat only renders when its scene changes, and does not when a texture
        finishes loading, so without a redraw its markers stay black until something else moves.
        """
        deadline = time.monotonic() + (timeout or self.timeout)

        def shoot() -> bytes:
            if redraw:
                self.evaluate(redraw)
                # Two animation frames: the page has drawn (and composited) the redrawn scene.
                self.evaluate("new Promise(r => requestAnimationFrame(() => "
                              "requestAnimationFrame(() => r(true))))")
            return self.screenshot_png()

        previous = shoot()
        while True:
            time.sleep(interval)
            png = shoot()
            if png == previous:
                break
            if time.monotonic() > deadline:
                raise BrowserError("the page kept changing; no still screenshot")
            previous = png
        if path is not None:
            Path(path).write_bytes(png)
        return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)

    def close(self) -> None:
        process = getattr(self, "_process", None)
        if process is not None and process.poll() is None:
            try:
                self._call("Browser.close")
            except (BrowserError, OSError):
                pass
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        for fd in ("_to_chromium", "_from_chromium"):
            if getattr(self, fd, None) is not None:
                os.close(getattr(self, fd))
                setattr(self, fd, None)
        self._log.close()
        self._profile.cleanup()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _log_tail(self, lines: int = 15) -> str:
        """The end of Chromium's output, without its harmless complaints about D-Bus."""
        try:
            self._log.seek(0)
            text = self._log.read().decode(errors="replace").splitlines()
        except (OSError, ValueError):
            return ""
        text = [line for line in text if "dbus" not in line]
        return "; Chromium's log ends:\n" + "\n".join(text[-lines:])
