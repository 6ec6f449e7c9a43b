"""The farm's progress in the terminal: frames done, rate and ETA.

On a terminal one line is redrawn in place (a bar); into a file or a pipe a line is
printed each time the count moves, so a log shows the same figures.
"""
from __future__ import annotations

import sys
import time

BAR = 24


class Progress:
    def __init__(self, total: int, done: int, stream=None):
        self.total, self.start_done, self.done = total, done, done
        self.stream = stream or sys.stdout
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.monotonic()
        self._shown = None
        self.update(done)

    def line(self) -> str:
        fraction = self.done / self.total if self.total else 1.0
        filled = int(round(fraction * BAR))
        new = self.done - self.start_done
        elapsed = time.monotonic() - self.t0
        rate = new / elapsed if elapsed > 0 and new else 0.0
        left = self.total - self.done
        eta = f"ETA {_clock(left / rate)}" if rate > 0 and left else ("done" if not left else "ETA -")
        return (f"[{'#' * filled}{'-' * (BAR - filled)}] {self.done}/{self.total} frames  "
                f"{rate:.2f} frames/s  {eta}  ({_clock(elapsed)})")

    def update(self, done: int) -> None:
        self.done = done
        if self.tty:
            self.stream.write("\r" + self.line() + "\x1b[K")
            self.stream.flush()
        elif done != self._shown:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
        self._shown = done

    def note(self, text: str) -> None:
        """A message between progress lines (the bar is redrawn after it)."""
        self.stream.write(("\r\x1b[K" if self.tty else "") + text + "\n")
        if self.tty:
            self.stream.write(self.line())
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
