"""Progress of a long job on stderr, fit for a terminal and for a log.

On a terminal :class:`Progress` draws one tqdm bar that it redraws in place.  Without one
(CI logs, ``| tee``, a batch system's output file) a redrawn bar becomes a new line per
update, so it writes instead one plain line per *finished* step::

    aris-design: [3/34] nonlinear validation: dwell 0.01 Hz y (12.4 s)

and nothing for the updates in between.  ``quiet`` silences both.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """Steps of a job: :meth:`step` names the one under way, :meth:`done` ends it.

    Parameters
    ----------
    quiet : bool
        Write nothing.
    total : int
        The number of steps.
    stream : file, optional
        Where to write (default ``sys.stderr``).
    prefix : str
        The start of each plain line (the program's name).
    """

    def __init__(self, quiet: bool, total: int, stream=None, prefix: str = "aris-design"):
        self.stream = sys.stderr if stream is None else stream
        self.quiet, self.total, self.prefix = quiet, int(total), prefix
        self.n, self.text, self.t0 = 0, "", time.perf_counter()
        self.bar = None
        if not quiet and _isatty(self.stream):
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, file=self.stream, leave=False,
                                bar_format="{desc} [{elapsed}] {bar:20} {n}/{total}")
            except ImportError:  # pragma: no cover - tqdm is a dependency
                self.bar = None

    def step(self, text: str) -> None:
        """The step now under way is ``text`` (redraws the bar; no line in a log).  A
        signal received earlier and swallowed by a library stops the command here
        (:func:`aris_ctrl.cli.interrupt.check`)."""
        from . import interrupt

        interrupt.check()
        self.text = text
        if self.bar is not None:
            self.bar.set_description_str(text)
            self.bar.refresh()

    def done(self, steps: int = 1) -> None:
        """The step under way has finished (``steps`` of the total; one line in a log)."""
        from . import interrupt

        interrupt.check()
        self.n += steps
        if self.bar is not None:
            self.bar.update(steps)
        elif not self.quiet:
            elapsed = time.perf_counter() - self.t0
            print(f"{self.prefix}: [{self.n}/{self.total}] {self.text} ({elapsed:.1f} s)",
                  file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
