"""A headless Chromium driven in real time over the DevTools protocol on a pipe (``--remote-debugging-pipe``).

The page tests of animated pages use it instead of ``--virtual-time-budget``: under virtual time, Chromium's
timers race ahead of the frames that drive an animation, so on a loaded machine a clip has moved a random
amount when the page is read. Here a test waits, in wall-clock time, for what it expects to see.

No dependency beyond the standard library: messages are JSON, each ended by a NUL byte, written to the
browser's fd 3 and read from its fd 4.
"""

import json
import os
import subprocess
import time
from pathlib import Path


def headless_chromium(chromium: str, profile: Path) -> list[str]:
    """The command line of a headless Chromium that renders WebGL in software, with its own profile and no
    network of its own; the caller adds its switches and the page."""
    return [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={profile}",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
    ]


class DevToolsError(RuntimeError):
    """The browser answered a command with an error, or went away."""


class HeadlessPage:
    """One page of a headless Chromium, opened on ``url``; use as a context manager.

    ``init_script`` runs in the page before any of its own scripts. ``evaluate(js)`` returns the value of a
    JavaScript expression on the page; ``wait_for(js, timeout_s)`` polls one until it is truthy.
    """

    def __init__(self, chromium: str, url: str, profile: Path, *, init_script: str = ""):
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def wire_fds():  # the browser reads commands on fd 3 and writes answers on fd 4
            commands, answers = os.dup(to_browser_r), os.dup(from_browser_w)  # safe if either is 3 or 4
            os.dup2(commands, 3)
            os.dup2(answers, 4)

        self._proc = subprocess.Popen(
            [*headless_chromium(chromium, profile), "--remote-debugging-pipe", "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=wire_fds,
            close_fds=False,
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next_id = 0
        target = self._command("Target.createTarget", url="about:blank")["targetId"]
        self._session = self._command("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        self._command("Page.enable", session=self._session)
        if init_script:
            self._command("Page.addScriptToEvaluateOnNewDocument", session=self._session, source=init_script)
        self._command("Page.navigate", session=self._session, url=url)
        self.wait_for("document.readyState === 'complete'", timeout_s=60)

    def __enter__(self) -> "HeadlessPage":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        try:
            self._command("Browser.close")
        except (DevToolsError, OSError):
            pass
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        os.close(self._to_browser)
        os.close(self._from_browser)

    def evaluate(self, expression: str):
        """The value of ``expression`` on the page (JSON-serialisable values only)."""
        result = self._command(
            "Runtime.evaluate", session=self._session, expression=expression, returnByValue=True
        )
        if "exceptionDetails" in result:
            raise DevToolsError(f"{expression!r} threw: {result['exceptionDetails'].get('text')}")
        return result["result"].get("value")

    def wait_for(self, expression: str, *, timeout_s: float, poll_s: float = 0.02):
        """Poll ``expression`` until it is truthy and return its value; TimeoutError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise TimeoutError(f"{expression!r} still {value!r} after {timeout_s} s")
            time.sleep(poll_s)

    def _command(self, method: str, *, session: str | None = None, **params):
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        while True:  # answers come in order of the browser's choosing, among events: read to ours
            answer = self._read_message()
            if answer.get("id") == self._next_id:
                if "error" in answer:
                    raise DevToolsError(f"{method}: {answer['error'].get('message')}")
                return answer.get("result", {})

    def _read_message(self) -> dict:
        while b"\0" not in self._buffer:
            chunk = os.read(self._from_browser, 1 << 16)
            if not chunk:
                raise DevToolsError(f"the browser closed its pipe (exit code {self._proc.poll()})")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)
