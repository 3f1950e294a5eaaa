"""The package's one progress bar: a line redrawn on a terminal, or a callback.

:class:`Progress` follows a long computation counted in points (sweeps, chunk by chunk);
:func:`bar` is the bar itself as text, for callers that print their own lines (``wedgejax
figures`` prints ``[#####---------------] 1/4`` before each figure).
"""

from __future__ import annotations

import math
import sys
import time

__all__ = ["Progress", "bar"]


def bar(done: int, total: int, width: int = 20, *, fill: str = "#", empty: str = "-", ends: str = "[]",
        count: bool = True) -> str:
    """Return ``"[####----] done/total"``: ``width`` cells filled in proportion to ``done / total``.

    ``ends`` are the two enclosing characters; ``count=False`` leaves out the ``done/total``
    numbers. The fraction is clipped to [0, 1].
    """
    frac = min(max(done / max(total, 1), 0.0), 1.0)
    filled = round(width * frac)
    text = ends[0] + fill * filled + empty * (width - filled) + ends[1]
    return f"{text} {done}/{total}" if count else text


class Progress:
    """A one-line progress bar on ``stream`` (stderr), or a callback ``progress(done, total)``.

    ``mode`` None: draw only when ``stream`` is a terminal, and only once the work has run for
    ``delay`` seconds [s] (short runs stay quiet); True: always draw; False: never; a callable:
    call it after every step with the numbers of points done and in all.
    """

    def __init__(self, total: int, mode=None, stream=None, delay: float = 2.0, label: str = "sweep"):
        self.total, self.label = int(total), label
        self.stream = sys.stderr if stream is None else stream
        self.callback = mode if callable(mode) else None
        if mode is None:
            isatty = getattr(self.stream, "isatty", None)
            self.enabled = bool(isatty and isatty())
        else:
            self.enabled = mode is True
        self.delay = 0.0 if mode is True else delay
        self.start = time.perf_counter()
        self.last_draw = -1.0
        self.drawn = False
        self.base = 0  # points already done when the clock started (resumed chunks)

    def resume(self, done: int) -> None:
        """Count ``done`` points as done before the start (they do not enter the rate)."""
        self.base = int(done)
        self.update(done)

    def update(self, done: int) -> None:
        """Report ``done`` points finished (redrawn at most ten times a second)."""
        if self.callback is not None:
            self.callback(int(done), self.total)
            return
        if not self.enabled:
            return
        now = time.perf_counter()
        elapsed = now - self.start
        if elapsed < self.delay or (now - self.last_draw < 0.1 and done < self.total):
            return
        self.last_draw = now
        frac = done / max(self.total, 1)
        rate = (done - self.base) / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float("inf")
        eta_text = f"{eta:.0f} s" if math.isfinite(eta) else "?"
        cells = bar(done, self.total, 30, empty=" ", ends="||", count=False)
        self.stream.write(f"\r{self.label} {100 * frac:5.1f}% {cells} {done:.3g}/{self.total:.3g} points, "
                          f"{rate:.3g}/s, {eta_text} left ")
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        """End the line (if one was drawn)."""
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False
