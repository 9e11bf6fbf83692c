"""Progress on stderr with one rule for every long command (``data synth``, ``train``, ``campaign``).

On a terminal: a tqdm bar. Otherwise (a CI log, a file, a pipe): a plain line every ``interval_s`` seconds and
one at the end, never a ``\\r`` redraw. Disabled: nothing at all.

Inside ``with progress_context("policy lstm, 1 of 5"):`` every bar and line started names that context after
its description (``campaign (policy lstm, 1 of 5): 3/8 runs ...``): a command that runs several campaigns
(``gripmpc benchmark``) says which one is running.
"""

from __future__ import annotations

import contextlib
import contextvars
import sys
import time
from collections.abc import Callable, Iterator
from typing import TextIO

LOG_INTERVAL_S = 5.0
"""Seconds between two plain progress lines when stderr is not a terminal."""

_CONTEXT: contextvars.ContextVar[str] = contextvars.ContextVar("gripmpc_progress_context", default="")


@contextlib.contextmanager
def progress_context(label: str) -> Iterator[None]:
    """Name ``label`` in the description of every :class:`Progress` started inside (nested ones joined)."""
    outer = _CONTEXT.get()
    token = _CONTEXT.set(f"{outer}, {label}" if outer else label)
    try:
        yield
    finally:
        _CONTEXT.reset(token)


class Progress:
    """Count ``total`` steps of ``unit`` and report them on ``stream`` (stderr by default).

    Args:
        total: steps expected.
        desc: what is counted, first word of each line (``"train"``); inside :func:`progress_context` the
            context follows in parentheses.
        unit: one step's name (``"epoch"``).
        enabled: False = report nothing (``--quiet``).
        stream: where to write (default ``sys.stderr``); a bar if ``stream.isatty()``, lines otherwise.
        interval_s: seconds between plain lines.
        clock: time source [s] (monotonic; a test passes its own).

    Raises:
        ValueError: if ``total`` < 0 or ``interval_s`` < 0.
    """

    def __init__(
        self,
        total: int,
        desc: str,
        unit: str,
        *,
        enabled: bool = True,
        stream: TextIO | None = None,
        interval_s: float = LOG_INTERVAL_S,
        clock: Callable[[], float] = time.monotonic,
    ):
        if total < 0:
            raise ValueError(f"total: expected >= 0, got {total}")
        if not interval_s >= 0:
            raise ValueError(f"interval_s: expected >= 0, got {interval_s}")
        context = _CONTEXT.get()
        desc = f"{desc} ({context})" if context else desc
        self.total, self.desc, self.unit = int(total), desc, unit
        self.done = 0
        self.postfix = ""
        self._stream = sys.stderr if stream is None else stream
        self._enabled = enabled
        self._interval = interval_s
        self._clock = clock
        self._start = self._last = clock()
        self._bar = None
        isatty = getattr(self._stream, "isatty", None)
        if enabled and isatty is not None and isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=unit, file=self._stream)

    def update(self, n: int = 1, postfix: str = "") -> None:
        """Count ``n`` more steps; ``postfix`` (e.g. ``"train MSE 3.41 N²"``) replaces the previous one."""
        self.done += n
        if postfix:
            self.postfix = postfix
        if self._bar is not None:
            if postfix:
                self._bar.set_postfix_str(postfix, refresh=False)
            self._bar.update(n)
        elif self._enabled and self._clock() - self._last >= self._interval:
            self._line()

    def write(self, message: str) -> None:
        """One message line (above the bar on a terminal)."""
        if not self._enabled:
            return
        if self._bar is not None:
            self._bar.write(message, file=self._stream)
        else:
            print(message, file=self._stream, flush=True)

    def close(self) -> None:
        """End the bar, or write the final line."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self._enabled:
            self._line()
            self._enabled = False

    def _line(self) -> None:
        now = self._clock()
        self._last = now
        pct = 100.0 * self.done / self.total if self.total else 100.0
        text = f"{self.desc}: {self.done}/{self.total} {self.unit}s ({pct:.0f} %), {now - self._start:.0f} s"
        print(text + (f", {self.postfix}" if self.postfix else ""), file=self._stream, flush=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
