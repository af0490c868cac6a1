"""SIGINT and SIGTERM during a long subcommand: stop cleanly, say what was kept.

Python turns SIGINT into :class:`KeyboardInterrupt`; SIGTERM (what ``kill``, a batch
system's time limit or a CI runner's cancel sends) kills the process at once by default,
so no ``finally`` runs and temporary files stay.  :func:`handled_signals` makes both raise
:class:`Interrupted` (a :class:`KeyboardInterrupt`), so every writer's clean-up runs — the
toolbox writes every output to a temporary name and renames it into place whole
(:mod:`aris_ctrl.files`), and the temporary names are removed on the way out.  A signal
that arrives inside compiled code (CasADi's integrators check for it) may surface as
another exception; :func:`received` still says a signal came, and the command line exits
``128 + signal number`` (130 for SIGINT, 143 for SIGTERM) either way.

A subcommand declares its outputs with :func:`expect`; after an interrupt,
:func:`kept_message` names those that are complete (written by this run, or there before
it and left untouched) — never a partial one, since none can exist.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

__all__ = ["Interrupted", "handled_signals", "check", "received", "exit_code", "expect",
           "kept_message", "SIGNALS"]

#: The signals handled, and the exit code each gives (128 + number, the shells' convention).
SIGNALS = {signal.SIGINT: 130, signal.SIGTERM: 143}


class Interrupted(KeyboardInterrupt):
    """The process received SIGINT or SIGTERM (``signum``)."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


_state = {"signum": None, "outputs": [], "start": 0.0, "active": False}


def _handler(signum, frame):
    _state["signum"] = signum
    raise Interrupted(signum)


@contextlib.contextmanager
def handled_signals() -> Iterator[None]:
    """Within the block SIGINT and SIGTERM raise :class:`Interrupted` (main thread only;
    elsewhere the block runs with the process's handlers unchanged)."""
    _state.update(signum=None, outputs=[], start=time.time())
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _handler) for s in SIGNALS}
    _state["active"] = True
    try:
        yield
    finally:
        _state["active"] = False
        for s, h in old.items():
            signal.signal(s, h)


def check() -> None:
    """Raise :class:`Interrupted` again if a signal came within the block: a library that
    caught the first one (CasADi's SWIG conversions and python-control have bare
    ``except:`` clauses) cannot make the command run on.  Called at every progress step."""
    if _state["active"] and _state["signum"] is not None:
        raise Interrupted(_state["signum"])


def received() -> int | None:
    """The signal received within the last :func:`handled_signals` block, or None."""
    return _state["signum"]


def exit_code(signum: int | None = None) -> int:
    """130 for SIGINT, 143 for SIGTERM (128 + the signal's number)."""
    signum = received() if signum is None else signum
    return SIGNALS.get(signum, 128 + int(signum or signal.SIGINT))


def expect(*paths) -> None:
    """Declare outputs the running subcommand writes (files or folders)."""
    _state["outputs"].extend(Path(p) for p in paths if p is not None)


def kept_message() -> str:
    """What the interrupted subcommand leaves: its complete outputs, or that there are
    none; and that no temporary file is left."""
    made, old = [], []
    for p in _state["outputs"]:
        if p.exists():
            (made if os.stat(p).st_mtime >= _state["start"] - 1 else old).append(str(p))
    parts = [f"kept {', '.join(made)} (complete)" if made else "no output was written"]
    if old:
        parts.append(f"left as they were: {', '.join(old)}")
    return "; ".join(parts) + "; no temporary files left"
