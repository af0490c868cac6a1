"""Progress output: one line per finished step in a log (no terminal), a bar redrawn in
place on a terminal, nothing with --quiet."""

from __future__ import annotations

import io

from aris_ctrl.cli.progress import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _job(prog: Progress, steps: int = 4, updates: int = 25) -> None:
    for k in range(steps):
        for u in range(updates):  # many updates within one step
            prog.step(f"step {k + 1}, part {u}")
        prog.done()
    prog.close()


def test_a_log_gets_one_line_per_finished_step():
    log = io.StringIO()
    _job(Progress(False, 4, stream=log))
    lines = log.getvalue().splitlines()
    assert len(lines) == 4 and "\r" not in log.getvalue()
    for k, line in enumerate(lines, 1):
        assert line.startswith(f"aris-design: [{k}/4] step {k}, part 24 (")


def test_a_terminal_gets_a_bar_redrawn_in_place_and_quiet_gets_nothing():
    tty = _Terminal()
    _job(Progress(False, 4, stream=tty))
    text = tty.getvalue()
    assert text.count("\r") > 4 and "\n" not in text and "step 4, part 24" in text
    quiet = _Terminal()
    _job(Progress(True, 4, stream=quiet))
    log = io.StringIO()
    _job(Progress(True, 4, stream=log))
    assert quiet.getvalue() == "" and log.getvalue() == ""
