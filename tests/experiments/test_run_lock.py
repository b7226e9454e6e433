"""The run lock has exactly one holder at a time (issue 14, point 2).

Many processes race for one run's lock, starting together (a barrier), from no lock file, from
an empty one (a holder killed between creating and writing it) and from a dead process's record;
a shared counter of the processes inside the lock must never exceed one.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lrpg.experiments.rundir import RunDir

N_PROCESSES = 6
TRIALS = 6


def _contender(path: str, barrier, inside, most, wins) -> None:
    barrier.wait()
    try:
        with RunDir(path).locked():
            with inside.get_lock():
                inside.value += 1
                most.value = max(most.value, inside.value)
            time.sleep(0.05)
            with inside.get_lock():
                inside.value -= 1
            with wins.get_lock():
                wins.value += 1
    except ValueError:
        pass  # refused: another process holds it


def _dead_pid() -> int:
    done = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    return int(done.stdout)


@pytest.mark.parametrize("start", ["no lock file", "empty lock file", "dead owner"])
def test_racing_processes_find_exactly_one_holder(tmp_path: Path, start: str):
    context = multiprocessing.get_context("fork")
    dead = _dead_pid()
    for trial in range(TRIALS):
        run = RunDir(tmp_path / f"run{trial}")
        run.path.parent.mkdir(parents=True, exist_ok=True)
        if start == "empty lock file":
            run.lock_path.write_text("")
        elif start == "dead owner":
            run.lock_path.write_text(json.dumps({"host": socket.gethostname(), "pid": dead}))
        barrier = context.Barrier(N_PROCESSES)
        inside, most, wins = context.Value("i", 0), context.Value("i", 0), context.Value("i", 0)
        processes = [
            context.Process(target=_contender, args=(str(run.path), barrier, inside, most, wins))
            for _ in range(N_PROCESSES)
        ]
        for process in processes:
            process.start()
        for process in processes:
            process.join(timeout=60)
            assert process.exitcode == 0
        assert most.value == 1, f"trial {trial}: {most.value} processes held the lock at once"
        assert wins.value >= 1
        assert not run.lock_path.exists()  # released by its last holder


def test_a_killed_holder_releases_the_lock(tmp_path: Path):
    """SIGKILL leaves the lock file with its record; the kernel lock is gone with the process,
    so the next process takes it at once (no waiting for a timeout)."""
    run = RunDir(tmp_path / "run")
    code = (
        "import sys, time; from lrpg.experiments.rundir import RunDir\n"
        f"with RunDir({str(run.path)!r}).locked():\n"
        "    print('held', flush=True); time.sleep(60)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ValueError, match="holds the file.s kernel lock"):
            with run.locked():
                pass
    finally:
        holder.kill()
        holder.wait()
    assert run.lock_path.exists()  # left behind by the killed process
    with run.locked():
        assert json.loads(run.lock_path.read_text())["pid"] == os.getpid()


def test_a_holder_that_lost_its_lock_stops_before_writing(tmp_path: Path):
    run = RunDir(tmp_path / "run")
    with run.locked():
        run.lock_path.write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "x"}))
        with pytest.raises(ValueError, match="lost its lock"):
            run.mark("TRAINED")
    assert run.lock_path.exists()  # another owner's lock is not removed
