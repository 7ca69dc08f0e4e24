"""A progress bar for long work: drawn on a terminal, silent when the output is not one.

Pipes, log files and CI see nothing (no carriage-return litter); a person at a terminal sees
``label [#####.....] 52% 3.1 s``. Redrawn at most every ``min_interval_s`` so a tight loop
does not spend its time printing.
"""

import sys
import time


class Progress:
    """``with Progress(total, 'scoring') as bar: ... bar.advance()``."""

    def __init__(self, total, label, stream=None, width=30, min_interval_s=0.1,
                 enabled=None, unit=None):
        """Draw on ``stream`` (default stderr) only if it is a terminal (or ``enabled``).

        ``unit`` (e.g. 'flights'): also show the rate and the time left.
        """
        self.unit = unit
        self._first_done = None
        self.total = max(float(total), 1e-12)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.min_interval_s = min_interval_s
        if enabled is None:
            isatty = getattr(self.stream, 'isatty', None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.done = 0.0
        self._start = time.monotonic()
        self._last_draw = -1.0
        self._drawn = -1.0

    def advance(self, amount=1.0):
        """Count ``amount`` more units done."""
        self.update(self.done + amount)

    def update(self, done):
        """Set the units done so far."""
        self.done = min(float(done), self.total)
        if self._first_done is None:   # what was done before timing began (a resumed run)
            self._first_done = self.done
            self._start = time.monotonic()
        if not self.enabled:
            return
        now = time.monotonic()
        finished = self.done >= self.total and self._drawn < self.total   # drawn once at 100%
        if finished or now - self._last_draw >= self.min_interval_s:
            self._last_draw = now
            self._draw(now)

    def line(self, now=None):
        """Return the bar as text (what a terminal shows)."""
        now = time.monotonic() if now is None else now
        fraction = self.done / self.total
        filled = int(round(fraction * self.width))
        text = (f'{self.label} [{"#" * filled}{"." * (self.width - filled)}] '
                f'{100.0 * fraction:3.0f}% {now - self._start:.1f} s')
        if self.unit and self._first_done is not None and now > self._start:
            rate = (self.done - self._first_done) / (now - self._start)
            left = (self.total - self.done) / rate if rate > 0 else float('inf')
            text += f', {rate:.0f} {self.unit}/s, ETA {left:.0f} s'
        return text

    def _draw(self, now):
        self._drawn = self.done
        self.stream.write('\r' + self.line(now))
        self.stream.flush()

    def close(self):
        """Finish the line (a terminal keeps the final bar; others saw nothing)."""
        if self.enabled:
            if self._drawn != self.done:
                self._draw(time.monotonic())
            self.stream.write('\n')
            self.stream.flush()
            self.enabled = False

    def __enter__(self):
        """Start drawing."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """End the line."""
        self.close()
