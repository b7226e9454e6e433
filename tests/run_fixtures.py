"""Run directories as a finished run leaves them, with hand-chosen episode returns (report tests)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lrpg.experiments.run_config import RunConfig
from lrpg.experiments.rundir import DONE_MARKER, RunDir, atomic_write_json, atomic_write_yaml


def write_finished_run(
    sweep: Path,
    name: str,
    config: RunConfig | Mapping[str, Any],
    returns: Mapping[str, list[float]],
    done: bool = True,
    length: int = 10,
) -> Path:
    """``sweep/name`` with ``config.yaml``, an ``evaluation.json`` holding ``returns`` per
    condition (every episode ``length`` steps long) and, when ``done``, the ``DONE`` marker."""
    if isinstance(config, RunConfig):
        config = config.as_dict()
    run = RunDir(sweep / name)
    run.path.mkdir(parents=True)
    atomic_write_yaml(run.config_path, dict(config))
    evaluation = {
        "run": {k: config[k] for k in ("method", "algo", "env_id", "seed", "preset")},
        "conditions": {c: {"returns": r, "lengths": [length] * len(r)} for c, r in returns.items()},
    }
    atomic_write_json(run.evaluation_path, evaluation)
    if done:
        run.mark(DONE_MARKER)
    return run.path
