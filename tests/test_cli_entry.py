"""The ``lrpg`` console entry: after Ctrl-C it exits at once, not after the work in flight.

A JAX cell's compiled call that is still running when Ctrl-C arrives held the process until it
finished (measured: an interrupted SA-PPO sweep lingered for minutes after printing
"interrupted"), because the interpreter's exit waits for it. The stand-in here is an exit
handler that sleeps: the interrupted exit must skip it, an ordinary exit must not.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

SCRIPT = """
import atexit, sys, time
import lrpg.cli
atexit.register(lambda: (time.sleep(30), print("exit handler ran", flush=True)))
lrpg.cli.main = lambda argv=None: {code}
print("interrupted", file=sys.stderr, flush=True)
lrpg.cli.entry()
"""


@pytest.mark.parametrize("code", [130, 0, 2])
def test_an_interrupted_command_exits_without_waiting(code: int) -> None:
    script = SCRIPT.format(code=code)
    if code != 130:  # the ordinary exit runs the handlers: keep the stand-in short
        script = script.replace("time.sleep(30)", "time.sleep(0)")
    start = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    elapsed = time.monotonic() - start
    assert done.returncode == code
    assert "interrupted" in done.stderr  # what was printed before the exit is not lost
    if code == 130:
        assert "exit handler ran" not in done.stdout and elapsed < 25
    else:
        assert "exit handler ran" in done.stdout
