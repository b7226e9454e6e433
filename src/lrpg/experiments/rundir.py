"""Run directories: one per (method, environment, seed), written atomically, resumable.

Layout of a run directory::

    config.yaml         the resolved run config (written first)
    model.zip           the trained SB3 model (only its weights are ever read back)
    training_state.json training counters and the lexicographic state, plain JSON
    vecnormalize.npz    VecNormalize statistics, plain arrays (continuous environments)
    monitor/            SB3 Monitor CSV files, one per training environment
    progress.csv        SB3 logger CSV (learning curves)
    tb/                 TensorBoard event files
    curves.csv          evaluation returns during training (clean, T1, T2)
    steps.json          the step count while training (the sweep's progress bar)
    checkpoint/         the latest checkpoint while training (removed once TRAINED is written)
    TRAINED             marker: training finished and model files are in place (their SHA-256)
    evaluation.json     the protocol's per-episode returns and lengths
    DONE                marker: the run is complete (written last; evaluation.json's SHA-256)

Every result file is written to a temporary name in the same directory and moved into place
with :func:`os.replace`, which is atomic on POSIX: a reader sees the old file or the new one,
never half of one. A run is complete exactly when ``DONE`` exists; the report reads nothing
else. A run found without ``TRAINED`` was interrupted during training: it resumes from its
checkpoint (:mod:`lrpg.experiments.checkpoint`) when it holds a complete one; otherwise its files
are moved, not deleted, to ``<sweep>/_aborted/`` and the run starts again from scratch; so is a
run whose
model files no longer match the digests in ``TRAINED`` (truncated, replaced). An
``evaluation.json`` that does not match ``DONE`` is moved aside and the run evaluated again.

Nothing in a run directory is unpickled when it is resumed or evaluated
(:mod:`lrpg.experiments.artifacts`): a directory from someone else is safe to open.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

if TYPE_CHECKING:
    from lrpg.experiments.run_config import RunConfig

CONFIG_FILE = "config.yaml"
MODEL_FILE = "model.zip"
TRAINING_STATE_FILE = "training_state.json"
VECNORMALIZE_FILE = "vecnormalize.npz"
#: what runs written before the npz format hold: a pickle, read only with ``--trust``
LEGACY_VECNORMALIZE_FILE = "vecnormalize.pkl"
MONITOR_DIR = "monitor"

#: A lock's holder refreshes the lock file's modification time this often (seconds).
LOCK_HEARTBEAT_S = 30.0
#: A lock from another host whose file has not been refreshed for this long is stale: its
#: holder died (a crashed Ray worker) or lost the shared file system. Generous, because the
#: hosts' clocks and the file server's may disagree by a few minutes.
LOCK_STALE_AFTER_S = 600.0
PROGRESS_FILE = "progress.csv"
TENSORBOARD_DIR = "tb"
TRAINED_MARKER = "TRAINED"
EVALUATION_FILE = "evaluation.json"
DONE_MARKER = "DONE"
ABORTED_DIR = "_aborted"


def fsync_file(path: str | os.PathLike[str]) -> None:
    """Flush a file's data to the disk (so that a power loss cannot leave it empty)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: str | os.PathLike[str]) -> None:
    """Flush a directory's entries (a rename into it survives a power loss once this returns)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # pragma: no cover - platforms that cannot open directories
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - file systems that refuse fsync on directories
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, fsync, replace,
    fsync of the folder)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def atomic_write_yaml(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as YAML to ``path`` atomically."""
    atomic_write_text(path, yaml.safe_dump(data, sort_keys=True))


def atomic_save(path: str | os.PathLike[str], save: Callable[[Path], None]) -> None:
    """Atomically produce ``path`` with a saver that writes to a given path (``model.save``).

    The saver writes to a temporary name with the same suffix in the same folder, which is
    flushed to the disk (fsync), moved into place, and the folder flushed too: after a power
    loss ``path`` is the old file or the complete new one, never an empty one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        save(tmp)
        fsync_file(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(path.parent)


def read_yaml(path: str | os.PathLike[str]) -> Any:
    """Load a YAML file."""
    return yaml.safe_load(Path(path).read_text())


def config_record(config: RunConfig | Mapping[str, Any]) -> dict[str, Any]:
    """A run config as ``config.yaml`` holds it (a :class:`RunConfig` or its mapping)."""
    from lrpg.experiments.run_config import RunConfig

    return config.as_dict() if isinstance(config, RunConfig) else dict(config)


VECTOR_FLAG_PREFIXES = ("sse4", "avx", "fma", "amx")
"""The ``/proc/cpuinfo`` flags a machine record keeps: the vector instruction sets, which
decide the float kernels that XLA and torch compile for a CPU."""


def cpu_from_cpuinfo(text: str) -> dict[str, Any]:
    """The first processor of a ``/proc/cpuinfo`` text: ``cpu`` (its ``model name``), ``cpu_id``
    (vendor, family, model and stepping) and ``cpu_vector_flags`` (its flags that start with
    one of :data:`VECTOR_FLAG_PREFIXES`, sorted); a field the text lacks is left out.

    A model name alone can hide a change of instruction set: two of the project's VMs both
    read ``AMD EPYC`` and trained different bits from one checkpoint (docs/design-notes.md,
    "Markers name the machine").
    """
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            break  # the first processor's block ends at its blank line
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    cpu: dict[str, Any] = {}
    if "model name" in fields:
        cpu["cpu"] = fields["model name"]
    parts = (
        ("", "vendor_id"),
        ("family ", "cpu family"),
        ("model ", "model"),
        ("stepping ", "stepping"),
    )
    named = [f"{label}{fields[key]}" for label, key in parts if key in fields]
    if named:
        cpu["cpu_id"] = " ".join(named)
    if "flags" in fields:
        flags = fields["flags"].split()
        cpu["cpu_vector_flags"] = sorted(f for f in flags if f.startswith(VECTOR_FLAG_PREFIXES))
    return cpu


def machine_description() -> dict[str, Any]:
    """What a run ran on, for its markers: the CPU (:func:`cpu_from_cpuinfo` of
    ``/proc/cpuinfo``: model name, family and model, vector instruction sets; else
    :func:`platform.processor`), the logical cores, the OS and Python, and the versions of the
    numerical packages already imported (torch, numpy, jax; none is imported for this)."""
    import platform
    import sys

    cpu: dict[str, Any] = {"cpu": platform.processor() or platform.machine()}
    with contextlib.suppress(OSError):
        cpu.update(cpu_from_cpuinfo(Path("/proc/cpuinfo").read_text()))
    packages = {
        name: str(getattr(sys.modules[name], "__version__", "unknown"))
        for name in ("torch", "numpy", "jax")
        if name in sys.modules
    }
    return {
        **cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        **packages,
    }


def runs_under(
    roots: Iterable[str | os.PathLike[str]], states: Collection[str] = ("done",)
) -> list[RunDir]:
    """The runs in one of ``states`` under sweep or run directories: a directory holding a
    ``config.yaml`` is a run, any other is searched one level down (skipping names that start
    with ``_``, such as ``_aborted/``), in name order.

    :raises ValueError: for a root that is not a directory.
    """
    runs: list[RunDir] = []
    for root in map(Path, roots):
        if not root.is_dir():
            raise ValueError(f"input {str(root)!r} is not a directory")
        candidates = [root] if (root / CONFIG_FILE).exists() else sorted(root.iterdir())
        for path in candidates:
            if path.is_dir() and not path.name.startswith("_") and RunDir(path).state in states:
                runs.append(RunDir(path))
    return runs


class RunDir:
    """The files of one run and its state (``new``, ``partial``, ``trained`` or ``done``)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r}, state={self.state!r})"

    def file(self, name: str) -> Path:
        return self.path / name

    @property
    def config_path(self) -> Path:
        return self.path / CONFIG_FILE

    @property
    def model_path(self) -> Path:
        return self.path / MODEL_FILE

    @property
    def vecnormalize_path(self) -> Path:
        return self.path / VECNORMALIZE_FILE

    @property
    def legacy_vecnormalize_path(self) -> Path:
        return self.path / LEGACY_VECNORMALIZE_FILE

    @property
    def training_state_path(self) -> Path:
        return self.path / TRAINING_STATE_FILE

    @property
    def evaluation_path(self) -> Path:
        return self.path / EVALUATION_FILE

    @property
    def state(self) -> str:
        """``done`` (DONE exists), ``trained`` (TRAINED exists), ``partial`` (anything else on
        disk) or ``new`` (no directory or an empty one)."""
        if (self.path / DONE_MARKER).exists():
            return "done"
        if (self.path / TRAINED_MARKER).exists():
            return "trained"
        if self.path.exists() and any(self.path.iterdir()):
            return "partial"
        return "new"

    @property
    def is_complete(self) -> bool:
        return self.state == "done"

    def read_config(self) -> dict[str, Any]:
        return read_yaml(self.config_path)

    def read_evaluation(self) -> dict[str, Any]:
        """The run's ``evaluation.json``, checked against the digest in ``DONE``.

        :raises ValueError: naming the file, when it is missing, not JSON, not an evaluation,
            or not the file ``DONE`` vouches for.
        """
        problems = self.damaged(DONE_MARKER)
        if problems:
            raise ValueError(
                f"run {str(self.path)!r} is damaged: {'; '.join(problems)}. Run the sweep again "
                "to evaluate it afresh (the damaged files are moved to _aborted/)."
            )
        return _read_evaluation_file(self.evaluation_path)

    def mark(
        self,
        marker: str,
        info: Mapping[str, Any] | None = None,
        files: tuple[str, ...] = (),
    ) -> None:
        """Write a marker file (``TRAINED`` or ``DONE``) atomically, with a JSON payload.

        :param files: names of files in the run directory that the marker vouches for: their
            SHA-256 is recorded under ``files`` and checked by :meth:`damaged`.

        The payload also records the machine (:func:`machine_description`): the same code, seeds
        and packages train other agents on another CPU (float results differ by instruction
        set), so a result is only reproducible bit for bit on the machine type it names. A run
        resumed on another machine names each in its ``TRAINED`` marker's ``trained_on``
        (:func:`lrpg.experiments.checkpoint.trained_on_so_far`); ``machine`` is the last one.
        """
        from lrpg.experiments.artifacts import file_digest

        self.check_lock()
        payload: dict[str, Any] = {
            "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "machine": machine_description(),
            **(info or {}),
        }
        if files:
            payload["files"] = {name: file_digest(self.path / name) for name in files}
        atomic_write_json(self.path / marker, payload)

    def damaged(self, marker: str) -> list[str]:
        """What is wrong with the files a marker vouches for (empty: intact, or no marker).

        Files whose SHA-256 the marker recorded must match it; markers written before digests
        were recorded are checked on content instead (``model.zip`` a readable zip with a
        ``policy.pth``, ``evaluation.json`` an evaluation).
        """
        from lrpg.experiments.artifacts import file_digest

        marker_path = self.path / marker
        if not marker_path.exists():
            return []
        try:
            payload = json.loads(marker_path.read_text())
            recorded = payload.get("files", {}) if isinstance(payload, dict) else None
            if not isinstance(recorded, dict):
                raise ValueError("not a marker payload")
        except (OSError, ValueError) as error:
            return [f"{marker} is unreadable ({error})"]
        problems: list[str] = []
        for name, digest in sorted(recorded.items()):
            path = self.path / str(name)
            if not path.is_file():
                problems.append(f"{name} is missing")
            elif file_digest(path) != digest:
                problems.append(
                    f"{name} does not match the SHA-256 recorded in {marker} "
                    "(truncated, corrupted or replaced)"
                )
        if marker == TRAINED_MARKER and MODEL_FILE not in recorded:
            problems += _check_model_zip(self.model_path)
        if marker == DONE_MARKER:
            try:
                _read_evaluation_file(self.evaluation_path)
            except ValueError as error:
                if not problems:
                    problems.append(str(error))
        return problems

    def archive(self, archive_root: str | os.PathLike[str] | None = None) -> Path:
        """Move this run's files aside (never delete them) and return where they went.

        The destination is ``<archive_root>/<run name>-<UTC time>[-n]``; by default
        ``archive_root`` is ``_aborted`` beside the run directory.
        """
        destination = self._archive_destination(archive_root)
        shutil.move(str(self.path), str(destination))
        return destination

    def archive_files(self, names: tuple[str, ...]) -> Path:
        """Move some of this run's files (those that exist) aside, into a new folder of
        ``_aborted/``; return the folder."""
        destination = self._archive_destination(None, suffix="-damaged")
        destination.mkdir(parents=True)
        for name in names:
            if (self.path / name).exists():
                shutil.move(str(self.path / name), str(destination / name))
        return destination

    def _archive_destination(
        self, archive_root: str | os.PathLike[str] | None, suffix: str = ""
    ) -> Path:
        root = Path(archive_root) if archive_root is not None else self.path.parent / ABORTED_DIR
        root.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        destination = root / f"{self.path.name}-{stamp}{suffix}"
        counter = 1
        while destination.exists():
            destination = root / f"{self.path.name}-{stamp}{suffix}-{counter}"
            counter += 1
        return destination

    @property
    def lock_path(self) -> Path:
        """``.<run name>.lock`` beside the run directory (outside it: archiving moves the run)."""
        return self.path.parent / f".{self.path.name}.lock"

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the run's lock while writing to it, so two processes (a sweep started twice, two
        Ray workers) never write one run at once.

        The lock is a kernel lock (``fcntl.flock``) on the lock file, which also holds its
        owner (host, pid, a random token). The kernel releases it when its process dies, even by
        SIGKILL, so on one host a lock is held exactly while its process runs and there is no
        stale lock to judge. On a shared (network) file system, where ``flock`` may not reach
        across hosts, the owner record decides: another host's record is respected while its
        heartbeat (the file's modification time, refreshed every :data:`LOCK_HEARTBEAT_S`
        seconds) is less than :data:`LOCK_STALE_AFTER_S` seconds old. A new owner takes over by
        writing its record to a temporary file, locking it and renaming it into place (atomic),
        and then checks that the lock file is still its own; it checks again before every
        destructive step (:meth:`claim` archiving files, :meth:`mark`), and releasing removes the
        lock file only while it is still its own.

        :raises ValueError: another live process holds the lock.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = _RunLock(self.lock_path, self.path)
        lock.acquire()
        self._lock: _RunLock | None = lock
        stop = threading.Event()
        heartbeat = threading.Thread(
            target=lock.refresh,
            args=(stop, LOCK_HEARTBEAT_S),
            name=f"lock heartbeat {self.path.name}",
            daemon=True,
        )
        heartbeat.start()
        try:
            yield
        finally:
            stop.set()
            heartbeat.join()
            self._lock = None
            lock.release()

    def check_lock(self) -> None:
        """Refuse to go on when this process took the run's lock and no longer owns it.

        Called before every destructive step; a no-op outside :meth:`locked`.
        :raises ValueError: the lock file is gone or holds another owner.
        """
        lock = getattr(self, "_lock", None)
        if lock is not None and not lock.owned():
            holder = _read_lock(self.lock_path)
            raise ValueError(
                f"run {str(self.path)!r}: this process (pid {os.getpid()}) lost its lock "
                f"{str(self.lock_path)!r} (now held by {holder}); stopping without writing"
            )

    def claim(self, config: RunConfig | Mapping[str, Any], verify_model: bool = True) -> str:
        """Prepare the directory for ``config`` and return the state to resume from.

        * ``done`` or ``trained`` with the same config: resume from there;
        * ``partial`` with a complete checkpoint (:mod:`~lrpg.experiments.checkpoint`):
          ``checkpoint``, training resumes from it;
        * ``partial`` otherwise: the interrupted files are archived and the run starts afresh;
        * ``done`` with an ``evaluation.json`` that does not match ``DONE``: both are moved to
          ``_aborted/`` and the run resumes as ``trained`` (evaluated again);
        * ``trained`` with model files that do not match ``TRAINED``: archived and trained afresh
          (unless not ``verify_model``: ``lrpg evaluate --trust`` on a model it was given);
        * a stored config that differs from ``config``: ``ValueError`` (nothing is touched).

        What was repaired is listed in :attr:`notes`.
        """
        self.notes: list[str] = []
        record = config_record(config)
        state = self.state
        if state in ("done", "trained", "partial") and self.config_path.exists():
            stored = self.read_config()
            if stored != record:
                raise ValueError(
                    f"run directory {str(self.path)!r} holds a run with a different config "
                    f"(differing keys: {sorted(diff_keys(stored, record))}); refusing to reuse "
                    "it. Use another output directory."
                )
        if state in ("done", "trained", "partial"):
            self.check_lock()
        if state == "done" and (problems := self.damaged(DONE_MARKER)):
            moved = self.archive_files((EVALUATION_FILE, DONE_MARKER))
            self.notes.append(f"{'; '.join(problems)}: moved to {str(moved)!r}, evaluating again")
            state = "trained"
        if state == "trained" and verify_model and (problems := self.damaged(TRAINED_MARKER)):
            self.notes.append(f"{'; '.join(problems)}: run archived, training again")
            state = "partial"
        if state == "partial" and self._has_checkpoint():
            self.notes.append("interrupted during training: resuming from its checkpoint")
            state = "checkpoint"
        if state == "partial":
            self.archive()
            state = "new"
        if state == "new":
            self.path.mkdir(parents=True, exist_ok=True)
            atomic_write_yaml(self.config_path, record)
        return state

    def _has_checkpoint(self) -> bool:
        from lrpg.experiments.checkpoint import latest_checkpoint

        return latest_checkpoint(self.path) is not None


def diff_keys(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> set[str]:
    """Dotted paths of the keys where two nested mappings differ."""
    keys: set[str] = set()
    for key in set(a) | set(b):
        name = f"{prefix}{key}"
        left, right = a.get(key, _MISSING), b.get(key, _MISSING)
        if isinstance(left, Mapping) and isinstance(right, Mapping):
            keys |= diff_keys(left, right, f"{name}.")
        elif left != right:
            keys.add(name)
    return keys


_MISSING = object()


def _read_evaluation_file(path: Path) -> dict[str, Any]:
    """An ``evaluation.json``, parsed and checked for its ``conditions``; errors name the file."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{str(path)!r} is missing") from None
    except (OSError, ValueError) as error:
        raise ValueError(f"{str(path)!r} is not valid JSON ({error})") from None
    conditions = data.get("conditions") if isinstance(data, dict) else None
    if not isinstance(conditions, dict) or not all(
        isinstance(c, dict) and isinstance(c.get("returns"), list) for c in conditions.values()
    ):
        raise ValueError(f"{str(path)!r} is not an evaluation (no conditions with returns)")
    return data


def _check_model_zip(path: Path) -> list[str]:
    """Problems with a ``model.zip`` whose digest no marker recorded (older runs)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            if bad is not None:
                return [f"{path.name}: member {bad!r} is corrupted"]
            if "policy.pth" not in archive.namelist():
                return [f"{path.name} holds no policy.pth"]
    except FileNotFoundError:
        return [f"{path.name} is missing"]
    except (OSError, zipfile.BadZipFile) as error:
        return [f"{path.name} is not a readable zip ({error})"]
    return []


#: file system types on which ``flock`` may not reach across hosts (judged by heartbeat)
SHARED_FILESYSTEMS: frozenset[str] = frozenset(
    {
        "nfs",
        "nfs4",
        "cifs",
        "smb3",
        "smbfs",
        "ceph",
        "glusterfs",
        "lustre",
        "gpfs",
        "beegfs",
        "9p",
        "afs",
        "ocfs2",
        "gfs2",
        "fuse.sshfs",
        "fuse.glusterfs",
        "fuse.cephfs",
        "fuse.juicefs",
        "fuse.s3fs",
        "fuse.gcsfuse",
    }
)


class _RunLock:
    """One process's hold on a run's lock file (see :meth:`RunDir.locked`)."""

    def __init__(self, path: Path, run_path: Path) -> None:
        import uuid

        self.path = path
        self.run_path = run_path
        self.owner = {"host": socket.gethostname(), "pid": os.getpid(), "token": uuid.uuid4().hex}
        self.fd: int | None = None

    def acquire(self) -> None:
        for _ in range(20):
            fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
            kernel = _flock(fd)
            if kernel is False:
                os.close(fd)
                self._refuse(_read_lock(self.path), "it holds the file's kernel lock")
            if not _same_file(fd, self.path):  # released (removed) or taken over meanwhile
                os.close(fd)
                continue
            try:
                holder = _read_fd(fd)
                if holder is not None and _is_alive(holder, _lock_age(self.path), kernel, self):
                    self._refuse(holder, _why_alive(holder))
                self._take_over(fd)
            finally:
                os.close(fd)
            if self.owned():
                return
            self._close()
        raise ValueError(
            f"could not take the lock {str(self.path)!r} of run {str(self.run_path)!r}: other "
            "processes keep replacing it"
        )

    def _take_over(self, fd: int) -> None:
        """Put a new lock file with this owner in place, atomically, holding its kernel lock."""
        tmp = self.path.with_name(f"{self.path.name}.{self.owner['token']}.tmp")
        new_fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_RDWR, 0o644)
        try:
            _flock(new_fd)
            os.write(new_fd, json.dumps(self.owner).encode())
            os.fsync(new_fd)
            os.replace(tmp, self.path)
        except BaseException:
            os.close(new_fd)
            Path(tmp).unlink(missing_ok=True)
            raise
        self.fd = new_fd

    def owned(self) -> bool:
        """Whether the lock file in place is the one this process wrote (and holds)."""
        if self.fd is None or not _same_file(self.fd, self.path):
            return False
        holder = _read_lock(self.path)
        return holder is not None and holder.get("token") == self.owner["token"]

    def refresh(self, stop: threading.Event, every: float) -> None:
        """Touch the lock file every ``every`` seconds until ``stop`` is set (the heartbeat)."""
        while not stop.wait(every):
            with contextlib.suppress(OSError, TypeError):  # a closed lock: the caller notices
                if self.fd is not None:
                    os.utime(self.fd)

    def release(self) -> None:
        """Remove the lock file if it is still this process's, then drop the kernel lock."""
        if self.owned():
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
        self._close()

    def _close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def _refuse(self, holder: Mapping[str, Any] | None, why: str) -> None:
        holder = holder or {}
        raise ValueError(
            f"run {str(self.run_path)!r} is being written by pid {holder.get('pid')} on "
            f"{holder.get('host')!r} (lock {str(self.path)!r}, refreshed "
            f"{_lock_age(self.path):.0f} s ago; {why}); not touching it"
        )


def _flock(fd: int) -> bool | None:
    """Take the kernel lock of ``fd`` without waiting: True, False (another process holds it)
    or None (the file system has no ``flock``: the owner record alone decides)."""
    import errno

    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as error:
        if error.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
            return None
        raise
    return True


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd``."""
    try:
        here, there = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino)


def _read_fd(fd: int) -> dict[str, Any] | None:
    """The owner record of an open lock file (None: empty or unreadable)."""
    try:
        data = os.pread(fd, 1 << 16, 0)
        holder = json.loads(data) if data else None
    except (OSError, ValueError):
        return None
    return holder if isinstance(holder, dict) else None


def on_shared_filesystem(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` lies on a network file system (:data:`SHARED_FILESYSTEMS`), judged
    from the longest mount point above it in ``/proc/self/mounts`` (False where unknown)."""
    try:
        mounts = Path("/proc/self/mounts").read_text().splitlines()
    except OSError:
        return False
    target = os.path.realpath(path)
    best, fstype = "", ""
    for line in mounts:
        parts = line.split()
        if len(parts) < 3:
            continue
        point = parts[1].replace("\\040", " ")
        inside = target == point or target.startswith(point.rstrip("/") + "/")
        if inside and len(point) >= len(best):
            best, fstype = point, parts[2]
    return fstype in SHARED_FILESYSTEMS


def _read_lock(path: Path) -> dict[str, Any] | None:
    try:
        holder = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # vanished or half-written
    return holder if isinstance(holder, dict) else None


def _lock_age(path: Path) -> float:
    """Seconds since the lock file was last written or refreshed (0 if it vanished)."""
    try:
        return max(0.0, time.time() - path.stat().st_mtime)
    except OSError:
        return 0.0


def _is_alive(holder: Mapping[str, Any], age: float, kernel: bool | None, lock: _RunLock) -> bool:
    """Whether the owner recorded in a lock file whose kernel lock this process just obtained
    (``kernel`` True; None where the file system has none) may still be running.

    With the kernel lock on a local file system: no, whatever host it names (a container
    restarted under a new hostname on the same machine included): the kernel would not have
    granted the lock while its process lived. On this host without a kernel lock: asked of the
    OS by pid. From another host on a shared file system: judged by the heartbeat, alive while
    the file was refreshed less than :data:`LOCK_STALE_AFTER_S` seconds ago.
    """
    if holder.get("token") == lock.owner["token"]:
        return False
    if holder.get("host") == socket.gethostname():
        return kernel is None and _pid_alive(holder.get("pid"))
    if kernel and not on_shared_filesystem(lock.path.parent):
        return False
    return age < LOCK_STALE_AFTER_S


def _why_alive(holder: Mapping[str, Any]) -> str:
    if holder.get("host") == socket.gethostname():
        return "that process is running"
    return (
        "it is on another host sharing this file system; its lock is taken over once its "
        f"heartbeat is {LOCK_STALE_AFTER_S:.0f} s old"
    )


def _pid_alive(pid: Any) -> bool:
    try:
        os.kill(int(pid), 0)
    except (TypeError, ValueError, ProcessLookupError, OverflowError):
        return False
    except PermissionError:
        return True
    return True
