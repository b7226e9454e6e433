"""Atomic writes and run-directory states."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from lrpg.experiments.rundir import (
    ABORTED_DIR,
    DONE_MARKER,
    TRAINED_MARKER,
    RunDir,
    atomic_save,
    atomic_write_text,
    cpu_from_cpuinfo,
    diff_keys,
)


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path: Path):
    target = tmp_path / "evaluation.json"
    atomic_write_text(target, "old")

    def failing_save(path: Path) -> None:
        path.write_text("half")
        raise RuntimeError("killed mid-write")

    with pytest.raises(RuntimeError):
        atomic_save(target, failing_save)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["evaluation.json"]  # no temp left


def test_states_and_claim(tmp_path: Path):
    config = {"method": "ppo", "seed": 0}
    run = RunDir(tmp_path / "run")
    assert run.state == "new"
    assert run.claim(config) == "new" and run.read_config() == config
    assert run.state == "partial"  # config written, nothing trained yet
    (run.path / "model.zip").write_bytes(b"weights")
    run.mark(TRAINED_MARKER, files=("model.zip",))
    assert run.state == "trained" and run.claim(config) == "trained"
    (run.path / "evaluation.json").write_text('{"conditions": {"clean": {"returns": [1.0]}}}')
    run.mark(DONE_MARKER, files=("evaluation.json",))
    assert run.state == "done" and run.is_complete and run.claim(config) == "done"


def test_markers_name_the_machine_the_run_ran_on(tmp_path: Path):
    """Another CPU trains other agents from the same code and seeds, so markers say which."""
    import numpy as np

    run = RunDir(tmp_path / "run")
    run.claim({"method": "ppo", "seed": 0})
    run.mark(DONE_MARKER, {"device": "cpu"})
    payload = json.loads((run.path / DONE_MARKER).read_text())
    machine = payload["machine"]
    assert isinstance(machine["cpu"], str) and machine["cpu"]
    assert machine["cores"] == os.cpu_count() and machine["numpy"] == np.__version__
    assert payload["device"] == "cpu"  # the caller's information is kept beside it


# two processors of one machine, as /proc/cpuinfo lists them (abridged)
CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 26
model\t\t: 2
model name\t: AMD EPYC
stepping\t: 1
flags\t\t: fpu sse2 ssse3 fma sse4_1 sse4_2 avx2 avx512f avx512bw avx_vnni avx sha_ni

processor\t: 1
vendor_id\t: GenuineIntel
model name\t: another CPU
"""


def test_the_cpu_is_named_with_its_generation_and_vector_instruction_sets():
    """Two CPU generations can both read "AMD EPYC": the family, model and vector flags tell
    them apart (the flags that decide the float kernels, sorted; the others left out)."""
    assert cpu_from_cpuinfo(CPUINFO) == {
        "cpu": "AMD EPYC",
        "cpu_id": "AuthenticAMD family 26 model 2 stepping 1",
        "cpu_vector_flags": ["avx", "avx2", "avx512bw", "avx512f", "avx_vnni", "fma"]
        + ["sse4_1", "sse4_2"],
    }
    older = CPUINFO.replace("cpu family\t: 26", "cpu family\t: 25").replace(" avx512f avx512bw", "")
    assert cpu_from_cpuinfo(older)["cpu_id"] == "AuthenticAMD family 25 model 2 stepping 1"
    assert "avx512f" not in cpu_from_cpuinfo(older)["cpu_vector_flags"]
    # a text without those fields (another kernel's format) gives only what it has
    assert cpu_from_cpuinfo("model name\t: some CPU\n") == {"cpu": "some CPU"}
    assert cpu_from_cpuinfo("") == {}


def test_partial_run_is_archived_not_deleted(tmp_path: Path):
    config = {"method": "ppo", "seed": 0}
    run = RunDir(tmp_path / "run")
    run.claim(config)
    (run.path / "model.zip").write_bytes(b"partial")
    assert run.claim(config) == "new"
    archived = list((tmp_path / ABORTED_DIR).iterdir())
    assert len(archived) == 1 and (archived[0] / "model.zip").read_bytes() == b"partial"
    assert sorted(p.name for p in run.path.iterdir()) == ["config.yaml"]


def test_claim_refuses_a_different_config_and_touches_nothing(tmp_path: Path):
    run = RunDir(tmp_path / "run")
    run.claim({"method": "ppo", "seed": 0, "hyperparams": {"gamma": 0.95}})
    run.mark(DONE_MARKER)
    before = {p.name: p.read_bytes() for p in run.path.iterdir()}
    with pytest.raises(
        ValueError, match=r"different config \(differing keys: \['hyperparams.gamma'\]\)"
    ):
        run.claim({"method": "ppo", "seed": 0, "hyperparams": {"gamma": 0.9}})
    assert {p.name: p.read_bytes() for p in run.path.iterdir()} == before


def test_diff_keys_nested():
    assert diff_keys({"a": {"b": 1, "c": 2}, "d": 1}, {"a": {"b": 1, "c": 3}, "e": 1}) == {
        "a.c",
        "d",
        "e",
    }


def test_a_run_written_by_a_live_process_is_refused(tmp_path: Path):
    import json
    import os
    import socket
    import subprocess
    import sys

    run = RunDir(tmp_path / "run")
    with run.locked():
        assert json.loads(run.lock_path.read_text())["pid"] == os.getpid()
        with pytest.raises(ValueError, match=r"is being written by pid \d+"):
            with RunDir(tmp_path / "run").locked():
                pass
    assert not run.lock_path.exists()  # released
    # a lock left behind by a process that died (SIGKILL) is taken over
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    run.lock_path.write_text(json.dumps({"host": socket.gethostname(), "pid": int(dead.stdout)}))
    with run.locked():
        assert json.loads(run.lock_path.read_text())["pid"] == os.getpid()


def test_locks_have_a_heartbeat_and_stale_remote_locks_are_taken_over(tmp_path: Path, monkeypatch):
    import json
    import os
    import time

    from lrpg.experiments import rundir

    monkeypatch.setattr(rundir, "LOCK_HEARTBEAT_S", 0.05)
    run = RunDir(tmp_path / "run")
    with run.locked():
        old = time.time() - 1000.0
        os.utime(run.lock_path, (old, old))
        time.sleep(0.5)
        assert time.time() - run.lock_path.stat().st_mtime < 1.0  # refreshed by the heartbeat
    assert not run.lock_path.exists()

    # on a local file system the kernel lock decides: a record naming another host (a container
    # restarted under a new hostname) whose lock the kernel grants is provably gone
    run.lock_path.write_text(json.dumps({"host": "some-other-host", "pid": 1}))
    with run.locked():
        assert json.loads(run.lock_path.read_text())["pid"] == os.getpid()

    # on a shared file system, a lock from another host is alive while its heartbeat is
    # recent, and taken over once stale
    monkeypatch.setattr(rundir, "on_shared_filesystem", lambda path: True)
    run.lock_path.write_text(json.dumps({"host": "some-other-host", "pid": 1}))
    with pytest.raises(ValueError, match=r"refreshed \d+ s ago"):
        with run.locked():
            pass
    stale = time.time() - rundir.LOCK_STALE_AFTER_S - 60.0
    os.utime(run.lock_path, (stale, stale))
    with run.locked():
        assert json.loads(run.lock_path.read_text())["pid"] == os.getpid()
    assert not run.lock_path.exists()
