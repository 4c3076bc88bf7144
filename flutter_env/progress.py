"""Progress of long runs, readable in a terminal and in a log file alike.

In a terminal a live ``tqdm`` bar; anywhere else (output redirected to a file, ``nohup``, a
batch job) a plain line every :data:`LINE_INTERVAL` seconds, with count, rate and time left,
since a bar's carriage returns make one unreadable line there. With ``log_file`` the same lines
are also appended to that file, whatever the terminal.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TextIO

__all__ = ["Progress", "track", "LINE_INTERVAL", "SETTLED_SHARE", "duration"]

LINE_INTERVAL = 30.0  # seconds between progress lines off a terminal: a few a minute, not a flood
# No time left is estimated before this share of the work (and at least SETTLED_UNITS of it) is
# done: the first units carry the start-up (numba compiling, caches filling) and would put the
# estimate off by orders of magnitude.
SETTLED_SHARE = 0.05
SETTLED_UNITS = 3


def duration(seconds: float) -> str:
    """``seconds`` as ``"1 h 02 min"``, ``"3 min 05 s"`` or ``"42 s"``."""
    seconds = max(int(round(seconds)), 0)
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours} h {minutes:02d} min"
    if minutes:
        return f"{minutes} min {secs:02d} s"
    return f"{secs} s"


class Progress:
    """Counts work done out of ``total`` and shows it.

    Parameters
    ----------
    total
        Units of work expected (``None`` if unknown: no percentage or time left).
    desc
        What is being done, first on every line.
    unit
        Name of one unit of work (``"step"``, ``"run"``).
    stream
        Where to show progress (default ``sys.stderr``): a bar if it is a terminal, lines if not.
    log_file
        A file that also receives every line (appended), terminal or not.
    interval
        Seconds between lines.
    start
        ``time.perf_counter()`` when the work began (default: now), for work that ran before
        its results are counted (a backend that hands them all back at the end).
    at_most
        ``total`` is a bound, not a plan (training that stops once it passes its validation): the
        time left is said to be at most what the rate gives.
    """

    def __init__(
        self,
        total: int | None,
        desc: str,
        unit: str = "step",
        stream: TextIO | None = None,
        log_file: str | Path | None = None,
        interval: float = LINE_INTERVAL,
        start: float | None = None,
        at_most: bool = False,
    ) -> None:
        if total is not None and total < 0:
            raise ValueError(f"Progress: total must be >= 0 or None, got {total}")
        if not interval > 0:
            raise ValueError(f"Progress: interval must be positive, got {interval}")
        self.total, self.desc, self.unit, self.interval = total, desc, unit, interval
        self.at_most = at_most
        self.stream = sys.stderr if stream is None else stream
        self.log_file = None if log_file is None else Path(log_file)
        self.done = 0
        self._last = time.perf_counter()
        self._start = self._last if start is None else start
        self._bar = None
        self._shown: int | None = None  # the count of the last line shown
        isatty = getattr(self.stream, "isatty", None)
        if isatty is not None and isatty():
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream, leave=False)
        else:  # a first line at once: what runs now, before its first unit is done
            self._emit(to_stream=True)

    def line(self) -> str:
        """The present state as one line: count, percentage, rate, elapsed and remaining time."""
        elapsed = time.perf_counter() - self._start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        text = f"{self.desc}: {self.done:,}"
        if self.total is not None:
            text += f"/{self.total:,} {self.unit}s ({self.done / max(self.total, 1):.0%})"
        else:
            text += f" {self.unit}s"
        text += f", {rate:,.1f} {self.unit}s/s, {duration(elapsed)}"
        if self.total is not None and 0 < rate and self.done < self.total:
            settled = self.done >= max(SETTLED_UNITS, SETTLED_SHARE * self.total)
            bound = "at most" if self.at_most else "about"
            text += f", {bound} {duration((self.total - self.done) / rate)} left" if settled else ", estimating"
        return text

    def _emit(self, to_stream: bool) -> None:
        text = self.line()
        self._shown = self.done
        if to_stream:
            print(text, file=self.stream, flush=True)
        if self.log_file is not None:
            with self.log_file.open("a") as handle:
                handle.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {text}\n")

    def update(self, n: int = 1) -> None:
        """Record ``n`` more units done; show a line if ``interval`` has passed since the last."""
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
        now = time.perf_counter()
        if now - self._last >= self.interval:
            self._last = now
            self._emit(to_stream=self._bar is None)

    def close(self) -> None:
        """Remove the bar (terminal) or write the final line (elsewhere), and log it, once: not
        again if the last update's line already said it."""
        bar, self._bar = self._bar, None
        in_terminal = bar is not None
        if bar is not None:
            bar.close()
        if self._shown != self.done or in_terminal:
            self._emit(to_stream=not in_terminal)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def track(iterable: Iterable, total: int | None, desc: str, unit: str = "run", **kwargs) -> Iterator:
    """Yield from ``iterable``, counting each item with a :class:`Progress` (arguments as there)."""
    with Progress(total, desc, unit, **kwargs) as progress:
        for item in iterable:
            yield item
            progress.update()
