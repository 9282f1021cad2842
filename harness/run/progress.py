"""Progress of long commands (evaluation protocols, matches, the report) on stderr.

:class:`Progress` is a tqdm bar with a known total when stderr is a terminal, and a
one-line status (``harness: eval: 12/30 episodes (40%), 1m05s, ~1m38s left``) at most
every ``every_s`` seconds, plus one at the end if the work took that long, when it is
not (a log file or CI keeps a trace instead of carriage returns; a quick command stays
quiet). The count never passes the total: ``update``
takes the number done so far, not an increment. Training's bar is the run context's
(:mod:`harness.run.lifecycle`); it goes the same way on a terminal.
"""

from __future__ import annotations

import sys
import time

STATUS_EVERY_S = 30.0


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes}m{seconds:02d}s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m"


class Progress:
    """A count from 0 to ``total`` of ``unit``\\ s, shown as described above; a context
    manager (the bar is closed, the last status printed, on exit). ``enabled=False``
    shows nothing."""

    def __init__(self, total: int, desc: str, *, unit: str = "episode", enabled: bool = True,
                 stream=None, every_s: float | None = None, tty: bool | None = None,
                 initial: int = 0):
        self.total = max(0, int(total))
        self.desc = desc
        self.unit = unit
        self.done = min(max(0, int(initial)), self.total)
        self._initial = self.done  # a resumed run: the rate counts from here
        self._stream = stream if stream is not None else sys.stderr
        self._every = STATUS_EVERY_S if every_s is None else every_s
        self._enabled = enabled and self.total > 0
        self._start = time.monotonic()
        self._last = self._start
        self._printed_at = -1
        self._bar = None
        if tty is None:
            tty = bool(getattr(self._stream, "isatty", lambda: False)())
        self._tty = tty
        if self._enabled and tty:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, desc=desc, unit=unit,
                             unit_scale=self.total >= 10_000, dynamic_ncols=True, leave=False,
                             file=self._stream)

    def update(self, done: int, what: str | None = None) -> None:
        """``done`` units are finished (clamped to the total); ``what`` names the last."""
        done = min(max(int(done), self.done), self.total)
        if not self._enabled:
            self.done = done
            return
        if self._bar is not None:
            self._bar.update(done - self.done)
            if what:
                self._bar.set_postfix_str(str(what), refresh=False)
            self.done = done
            return
        self.done = done
        now = time.monotonic()
        if now - self._last >= self._every and done < self.total:
            self._last = now
            self._status(what)

    def _status(self, what: str | None = None) -> None:
        elapsed = time.monotonic() - self._start
        line = (f"harness: {self.desc}: {self.done:,}/{self.total:,} {self.unit}s "
                f"({self.done / self.total:.0%}), {_duration(elapsed)}")
        if self._initial < self.done < self.total:
            rate = (self.done - self._initial) / max(elapsed, 1e-9)
            line += f", ~{_duration((self.total - self.done) / rate)} left"
        if what:
            line += f" ({what})"
        self._printed_at = self.done
        print(line, file=self._stream, flush=True)

    def clear(self) -> None:
        """Take the bar off the terminal for a while (another bar shows: a stage's run)."""
        if self._bar is not None:
            self._bar.clear()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif (self._enabled and self._printed_at != self.done
              and time.monotonic() - self._start >= self._every):
            self._status()  # a work that took a while ends with its count; a quick one is quiet

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
