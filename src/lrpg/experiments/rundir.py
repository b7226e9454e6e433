"""Run directories: one per (method, environment, seed), written atomically, resumable.

Layout of a run directory::

    config.yaml         the resolved run config (written first)
    model.zip           the trained SB3 model (only its weights are ever read back)
    training_state.json training counters and the lexicographic state, plain JSON
    vecnormalize.npz    VecNormalize statistics, plain arrays (continuous environments)
    monitor/            SB3 Monitor CSV files, one per training environment
    progress.csv        SB3 logger CSV (learning curves)
    tb/                 TensorBoard event files
    TRAINED             marker: training finished and model files are in place (their SHA-256)
    evaluation.json     the protocol's per-episode returns and lengths
    DONE                marker: the run is complete (written last; evaluation.json's SHA-256)

Every result file is written to a temporary name in the same directory and moved into place
with :func:`os.replace`, which is atomic on POSIX: a reader sees the old file or the new one,
never half of one. A run is complete exactly when ``DONE`` exists; the report reads nothing
else. A run found without ``TRAINED`` was interrupted during training: its files are moved,
not deleted, to ``<sweep>/_aborted/`` and the run starts again from scratch; so is a run whose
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
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import yaml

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
        """
        from lrpg.experiments.artifacts import file_digest

        payload: dict[str, Any] = {
            "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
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
        """Hold the run's lock file while writing to it, so two processes (a sweep started twice)
        never write one run at once.

        While held, a background thread refreshes the file's modification time every
        :data:`LOCK_HEARTBEAT_S` seconds. A lock is taken over when it is stale: left by a dead
        process on this host, or by a process on another host (a Ray worker) whose heartbeat
        stopped more than :data:`LOCK_STALE_AFTER_S` seconds ago.

        :raises ValueError: another live process holds the lock.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        owner = {"host": socket.gethostname(), "pid": os.getpid()}
        for _ in range(2):
            try:
                fd = os.open(self.lock_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                holder, age = _read_lock(self.lock_path), _lock_age(self.lock_path)
                if holder is not None and _is_alive(holder, age):
                    raise ValueError(
                        f"run {str(self.path)!r} is being written by pid {holder.get('pid')} on "
                        f"{holder.get('host')!r} (lock {str(self.lock_path)!r}, refreshed "
                        f"{age:.0f} s ago; a lock from another host is "
                        f"taken over once it is {LOCK_STALE_AFTER_S:.0f} s old); not touching it"
                    ) from None
                self.lock_path.unlink(missing_ok=True)  # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as handle:
                json.dump(owner, handle)
            break
        else:  # pragma: no cover - another process re-created the lock in between
            raise ValueError(f"could not take the lock {str(self.lock_path)!r}")
        stop = threading.Event()
        heartbeat = threading.Thread(
            target=_refresh_lock,
            args=(self.lock_path, stop, LOCK_HEARTBEAT_S),
            name=f"lock heartbeat {self.path.name}",
            daemon=True,
        )
        heartbeat.start()
        try:
            yield
        finally:
            stop.set()
            heartbeat.join()
            self.lock_path.unlink(missing_ok=True)

    def claim(self, config: Mapping[str, Any], verify_model: bool = True) -> str:
        """Prepare the directory for ``config`` and return the state to resume from.

        * ``done`` or ``trained`` with the same config: resume from there;
        * ``partial``: the interrupted files are archived and the run starts afresh;
        * ``done`` with an ``evaluation.json`` that does not match ``DONE``: both are moved to
          ``_aborted/`` and the run resumes as ``trained`` (evaluated again);
        * ``trained`` with model files that do not match ``TRAINED``: archived and trained afresh
          (unless not ``verify_model``: ``lrpg evaluate --trust`` on a model it was given);
        * a stored config that differs from ``config``: ``ValueError`` (nothing is touched).

        What was repaired is listed in :attr:`notes`.
        """
        self.notes: list[str] = []
        state = self.state
        if state in ("done", "trained", "partial") and self.config_path.exists():
            stored = self.read_config()
            if stored != dict(config):
                raise ValueError(
                    f"run directory {str(self.path)!r} holds a run with a different config "
                    f"(differing keys: {sorted(diff_keys(stored, config))}); refusing to reuse "
                    "it. Use another output directory."
                )
        if state == "done" and (problems := self.damaged(DONE_MARKER)):
            moved = self.archive_files((EVALUATION_FILE, DONE_MARKER))
            self.notes.append(f"{'; '.join(problems)}: moved to {str(moved)!r}, evaluating again")
            state = "trained"
        if state == "trained" and verify_model and (problems := self.damaged(TRAINED_MARKER)):
            self.notes.append(f"{'; '.join(problems)}: run archived, training again")
            state = "partial"
        if state == "partial":
            self.archive()
            state = "new"
        if state == "new":
            self.path.mkdir(parents=True, exist_ok=True)
            atomic_write_yaml(self.config_path, dict(config))
        return state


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


def _read_lock(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # vanished or half-written: treated as stale


def _refresh_lock(path: Path, stop: threading.Event, every: float) -> None:
    """Touch ``path`` every ``every`` seconds until ``stop`` is set (the lock's heartbeat)."""
    while not stop.wait(every):
        with contextlib.suppress(OSError):  # a vanished lock is the caller's to notice
            os.utime(path)


def _lock_age(path: Path) -> float:
    """Seconds since the lock file was last written or refreshed (0 if it vanished)."""
    try:
        return max(0.0, time.time() - path.stat().st_mtime)
    except OSError:
        return 0.0


def _is_alive(holder: Mapping[str, Any], age: float) -> bool:
    """Whether a lock's process still runs: on this host, asked of the OS; on another host,
    judged by the heartbeat (refreshed less than :data:`LOCK_STALE_AFTER_S` seconds ago)."""
    if holder.get("host") != socket.gethostname():
        return age < LOCK_STALE_AFTER_S
    try:
        os.kill(int(holder["pid"]), 0)
    except (KeyError, TypeError, ValueError, ProcessLookupError):
        return False
    except PermissionError:
        return True
    return True
