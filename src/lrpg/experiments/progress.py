"""Step-level progress of a sweep: steps done, rate and ETA across its running runs.

Each run keeps ``steps.json`` in its directory current while it trains (:class:`StepsReporter`,
an SB3 callback, at most once a second). The sweep process reads these files every couple of
seconds (:class:`StepsMonitor`, a thread) and shows the sum on a second progress bar, beside
the bar of finished runs. Files are read, never trusted: a missing or unreadable one counts as
0 steps. The local pool and Ray on one machine share the sweep directory; Ray workers on other
hosts report only if the directory is on a shared file system (else the steps bar stands still
and the runs bar still counts finished runs).
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

#: the run's step count while it trains
STEPS_FILE = "steps.json"


def write_steps(path: str | os.PathLike[str], num_timesteps: int, total: int) -> None:
    """Replace ``path`` with the step count (no fsync: a display, not a result)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"num_timesteps": int(num_timesteps), "total": int(total)}))
    os.replace(tmp, path)


def read_steps(run_path: str | os.PathLike[str]) -> int:
    """The steps a run reported (0 when it has not, or the file is unreadable)."""
    try:
        data = json.loads((Path(run_path) / STEPS_FILE).read_text())
        steps = data.get("num_timesteps", 0) if isinstance(data, dict) else 0
    except (OSError, ValueError):
        return 0
    return steps if isinstance(steps, int) and steps >= 0 else 0


class StepsReporter(BaseCallback):
    """Writes ``steps.json`` at the end of each rollout, at most every ``every_s`` seconds, and
    when training ends. It reads nothing back and draws no random number: training is unchanged
    by it."""

    def __init__(self, path: str | os.PathLike[str], total: int, every_s: float = 1.0) -> None:
        super().__init__()
        self.path, self.total, self.every_s = Path(path), int(total), float(every_s)
        self._last: float | None = None

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        import time

        now = time.monotonic()
        if self._last is None or now - self._last >= self.every_s:
            self._last = now
            write_steps(self.path, self.model.num_timesteps, self.total)

    def _on_training_end(self) -> None:
        write_steps(self.path, self.model.num_timesteps, self.total)


class StepsMonitor:
    """A thread that sums the steps of a sweep's pending runs into a tqdm bar every
    ``every_s`` seconds (tqdm's own rate and ETA then read steps, not runs).

    :param runs: ``(run directory, its n_timesteps)`` of the runs still to train or finish.
    """

    def __init__(
        self,
        runs: Sequence[tuple[str | os.PathLike[str], int]],
        progress: bool,
        every_s: float = 2.0,
    ) -> None:
        from tqdm.auto import tqdm

        self.runs = [(Path(path), int(total)) for path, total in runs]
        total = sum(total for _, total in self.runs)
        # what resumed runs did before this sweep started: the bar's rate and ETA count only
        # the steps made since
        self.bar: Any = tqdm(
            total=total,
            initial=self.done(),
            desc="steps",
            unit="step",
            unit_scale=True,
            disable=not progress,
        )
        self.every_s = every_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, name="sweep steps", daemon=True)
        self.enabled = progress and total > 0

    def done(self) -> int:
        """Steps reported by the pending runs so far (each at most its own total)."""
        return sum(min(read_steps(path), total) for path, total in self.runs)

    def _poll(self) -> None:
        while not self._stop.wait(self.every_s):
            self.update()

    def update(self) -> None:
        done = self.done()
        if done > self.bar.n:
            self.bar.update(done - self.bar.n)

    def __enter__(self) -> StepsMonitor:
        if self.enabled:
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        if self.enabled:
            self.update()
        self.bar.close()


__all__ = ["STEPS_FILE", "StepsMonitor", "StepsReporter", "read_steps", "write_steps"]
