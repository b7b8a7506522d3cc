"""The one progress display of ``ucm run`` (embedded, lockstep and realtime alike).

On a terminal it is a tqdm bar on stderr::

    [ucm]  37%|██████▎          | t = 9.22 / 25 s, tick 922 [0:07<0:12, 131 ticks/s]

(percent, sim time, the rate and the ETA; an embedded run counts sim seconds instead of
ticks, so its rate reads ``sim-s/s``, and it adds the integrator's step size). The rate is
the mean since the first update (`RunProgress.rate`), the same figure on the bar and the
plain lines; a run whose first update is already its end (a compiled embedded run reports
once per segment) gets the mean since the display started. When stderr is
not a terminal (a CI log, a test reading the pipe) the bar becomes a plain line at the first
update, then at most one every `PLAIN_INTERVAL` (5) seconds of wall time, and one at the end::

    [ucm] t = 9.22 / 25 s (36.9 %), tick 922, 131 ticks/s, 0:07 elapsed, ETA 0:12

Lines the run prints meanwhile (warnings, the nodes' output) go through `RunProgress.write`
or the `RunProgress.stream` wrapper, so that they appear above the bar instead of inside it.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import threading
import time
from typing import TextIO

#: wall time between two plain progress lines (stderr not a terminal) [s]; the environment
#: variable ``UCM_PROGRESS_INTERVAL`` overrides it (the tests, which follow a run tick by
#: tick, set 1)
PLAIN_INTERVAL = 5.0
#: shortest wall time between two redraws of the bar [s]
BAR_INTERVAL = 0.5


def _clock(seconds: float) -> str:
    """Wall seconds as ``m:ss`` (``h:mm:ss`` from an hour on)."""
    if not math.isfinite(seconds):
        return '?'
    s = round(seconds)
    h, rest = divmod(s, 3600)
    return f'{h}:{rest // 60:02d}:{rest % 60:02d}' if h else f'{rest // 60}:{rest % 60:02d}'


def plain_interval() -> float:
    """`PLAIN_INTERVAL`, or ``UCM_PROGRESS_INTERVAL`` [s] when set (a number >= 0)."""
    text = os.environ.get('UCM_PROGRESS_INTERVAL', '').strip()
    if not text:
        return PLAIN_INTERVAL
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f'`UCM_PROGRESS_INTERVAL` must be a number of seconds >= 0, got {text!r}')
    return value


def is_terminal(stream: TextIO) -> bool:
    """Whether `stream` shows a live bar: a TTY and not ``TERM=dumb``."""
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        return False
    return tty and os.environ.get('TERM', '') != 'dumb'


class RunProgress:
    """Progress of one run towards `total` sim seconds, on `stream` (default stderr).

    Parameters
    ----------
    total : float
        Sim time at the end of the run [s].
    total_ticks : int, optional
        Ticks of a ROS run (lockstep, realtime): the bar counts ticks and shows ticks/s.
        Without it (an embedded run) it counts sim seconds and shows sim-s per wall-s.
    stream : text stream, optional
        Where the display goes (default ``sys.stderr``).
    bar : bool, optional
        A live tqdm bar (default: when `stream` is a terminal, `is_terminal`) or plain lines.
    interval : float, optional
        Wall time between plain lines [s] (default `plain_interval`).
    """

    def __init__(
        self,
        total: float,
        total_ticks: int | None = None,
        stream: TextIO | None = None,
        bar: bool | None = None,
        interval: float | None = None,
    ):
        if not (math.isfinite(total) and total > 0):
            raise ValueError(f'`total` must be a positive number of seconds, got {total}')
        self.total = float(total)
        self.total_ticks = total_ticks
        self.out = sys.stderr if stream is None else stream
        self.use_bar = is_terminal(self.out) if bar is None else bar
        self.interval = plain_interval() if interval is None else interval
        self.start = time.monotonic()
        self.first: tuple[float, float] | None = None  # (wall, count) of the first update
        self.t = 0.0
        self.tick: int | None = None
        self.note = ''
        self.printed_at = -math.inf
        self.pending = False  # an update not shown yet (plain lines)
        self.closed = False
        self._bar = None
        self._lock = threading.RLock()
        self.stream = _LineWriter(self)

    # -- what the run reports ------------------------------------------------------------
    def update(self, t: float, tick: int | None = None, note: str = '') -> None:
        """The run reached sim time `t` [s] (and `tick`); `note` is shown after it."""
        with self._lock:
            if self.closed:
                return
            now = time.monotonic()
            self.t, self.note = float(t), note
            if tick is not None:
                self.tick = int(tick)
            if self.first is None:
                self.first = (now, self._count())
            interval = BAR_INTERVAL if self.use_bar else self.interval
            if now - self.printed_at < interval:
                self.pending = True
            elif self.use_bar:
                self._draw_bar(now)
            else:
                self._print_line(now)

    def write(self, text: str) -> None:
        """A line (or lines) of text above the bar; the bar is redrawn below it."""
        with self._lock:
            if self._bar is not None and not self.closed:
                self._bar.write(text.rstrip('\n'), file=self.out)
            else:
                self.out.write(text if text.endswith('\n') else text + '\n')
                self.out.flush()

    def close(self) -> None:
        """The final state stays on screen (bar) or is printed (plain lines, if new)."""
        with self._lock:
            if self.closed:
                return
            if self._bar is not None:
                self._draw_bar(time.monotonic())
                self._bar.close()
            elif self.pending:
                self._print_line(time.monotonic())
            self.closed = True
            self.stream.flush()  # a partial line written meanwhile

    # -- display -------------------------------------------------------------------------
    def _count(self) -> float:
        if self.total_ticks is not None:
            return float(self.tick or 0)
        return self.t

    def _sim_text(self) -> str:
        width = len(f'{self.total:g}') + 2  # a steady width: the bar does not jump
        text = f't = {self.t:>{width}.6g} / {self.total:g} s'
        if self.tick is not None:
            text += f', tick {self.tick}'
        return text + (f', {self.note}' if self.note else '')

    def _draw_bar(self, now: float) -> None:
        self.printed_at, self.pending = now, False
        if self._bar is None:
            self._bar = _make_bar(self)
        # n is set, not added, so a run that stalls still redraws (its elapsed time, its
        # note); rate and ETA are `RunProgress.rate`'s (`_make_bar`)
        self._bar.sim = self._sim_text()
        self._bar.n = self._count()
        self._bar.refresh()

    def rate(self, now: float) -> float:
        """Ticks (sim seconds) per wall second: the mean since the first update, or since
        the display started (from 0) when nothing moved after the first update; NaN before
        any wall time passed."""
        count = self._count()
        if self.first is not None and count != self.first[1] and now > self.first[0]:
            return (count - self.first[1]) / (now - self.first[0])
        return count / (now - self.start) if now > self.start else math.nan

    def _rate_text(self, now: float) -> str:
        unit = 'ticks/s' if self.total_ticks is not None else 'sim-s/s'
        rate = self.rate(now)
        if not math.isfinite(rate):
            return f'? {unit}'
        return f'{rate:.0f} {unit}' if rate >= 100 else f'{rate:.3g} {unit}'

    def _eta(self, now: float) -> float:
        total = self.total_ticks if self.total_ticks is not None else self.total
        rate = self.rate(now)
        return (total - self._count()) / rate if rate > 0 else math.nan

    def _print_line(self, now: float) -> None:
        self.printed_at, self.pending = now, False
        total = self.total_ticks if self.total_ticks is not None else self.total
        count = self._count()
        pct = 100.0 * count / total if total else 100.0
        head = f'[ucm] t = {self.t:.6g} / {self.total:g} s ({pct:.1f} %)'
        tick = f', tick {self.tick}' if self.tick is not None else ''
        note = f', {self.note}' if self.note else ''
        self.out.write(
            f'{head}{tick}, {self._rate_text(now)}, {_clock(now - self.start)} elapsed, '
            f'ETA {_clock(self._eta(now))}{note}\n'
        )
        self.out.flush()


def _make_bar(progress: RunProgress):
    from tqdm import tqdm

    class _Bar(tqdm):
        """tqdm with the sim time as a field of its format (``{sim}``)."""

        sim = progress._sim_text()  # already there when tqdm draws in __init__

        @property
        def format_dict(self):
            # rate and ETA as on the plain lines (`RunProgress.rate`), not tqdm's own
            now = time.monotonic()
            return {
                **super().format_dict,
                'sim': self.sim,
                'ucm_rate': progress._rate_text(now),
                'ucm_elapsed': _clock(now - progress.start),
                'ucm_eta': _clock(progress._eta(now)),
            }

    ticks = progress.total_ticks is not None
    # the terminal's size (tqdm's own probe gives -1 on a pty without one, and draws nothing)
    size = shutil.get_terminal_size((100, 24))
    bar = _Bar(
        total=progress.total_ticks if ticks else progress.total,
        initial=progress._count(),
        unit=' ticks' if ticks else ' sim-s',
        unit_scale=True,
        file=progress.out,
        mininterval=BAR_INTERVAL,
        smoothing=0,
        ncols=min(size.columns if size.columns > 20 else 100, 120),
        nrows=size.lines if size.lines > 1 else 24,
        leave=True,
        bar_format='[ucm] {percentage:3.0f}%|{bar}| {sim} [{ucm_elapsed}<{ucm_eta}, {ucm_rate}]',
    )
    return bar


class _LineWriter:
    """A text stream for `print`: whole lines go to `RunProgress.write` (above the bar)."""

    def __init__(self, progress: RunProgress):
        self.progress = progress
        self.buffer = ''
        self._lock = threading.Lock()

    def write(self, text: str) -> int:
        with self._lock:
            self.buffer += text
            *lines, self.buffer = self.buffer.split('\n')
        for line in lines:
            self.progress.write(line)
        return len(text)

    def flush(self) -> None:
        with self._lock:
            rest, self.buffer = self.buffer, ''
        if rest:
            self.progress.write(rest)

    def isatty(self) -> bool:
        return is_terminal(self.progress.out)
