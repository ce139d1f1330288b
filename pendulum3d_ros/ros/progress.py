"""The progress line of `pendulum3d run`: sim time, real-time factor, share done."""

import sys
import threading
from typing import Optional


def format_progress(t_sim: float, duration: float, wall: float) -> str:
    """Return the progress line at sim time `t_sim` [s] after `wall` seconds (duration 0: open)."""
    rtf = t_sim / wall if wall > 0 else 0.0
    if not duration:
        return f'  t = {t_sim:7.3f} s sim (until Ctrl-C)   real-time factor {rtf:5.2f}'
    return (f'  t = {t_sim:7.3f} / {duration:g} s sim   real-time factor {rtf:5.2f}   '
            f'{t_sim / duration * 100:5.1f} %')


class ProgressLine:
    """
    The run's progress on `stream`, written by a thread of its own.

    On a terminal one line redrawn every 0.5 s; otherwise (a log file, a pipe) a line every
    30 s. A write that blocks (a pipe nobody reads) stalls this thread only, never the
    launcher's executor: its run monitor reads the controller's summaries, and with
    keep_samples the per-step topics a lockstep plant then waits for (doc/decisions/0014).
    """

    def __init__(self, stream=sys.stderr, period: Optional[float] = None):
        self.stream = stream
        self.tty = stream.isatty()
        self.period = period or (0.5 if self.tty else 30.0)
        self.text = None
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._write, name='progress', daemon=True)
        self.thread.start()

    def show(self, text: str) -> None:
        """Make `text` the line written next."""
        self.text = text

    def _write(self) -> None:
        while not self.stop.wait(self.period):
            if self.text is not None:
                self.stream.write(f'\r{self.text}' if self.tty else f'{self.text}\n')
                self.stream.flush()

    def close(self, text: Optional[str] = None) -> None:
        """Stop the thread (it may stay blocked in a write); write `text` as the last line."""
        self.stop.set()
        self.thread.join(timeout=1.0)
        if text is not None:
            print(f'\r{text}' if self.tty else text, file=self.stream)
