"""Score trained agents again under another evaluation protocol, without retraining them.

``lrpg reevaluate SRC [SRC ...] --out DST --set protocol.KEY=VALUE ...`` copies every trained run
of the source sweeps into ``DST/<run name>/`` -- its model files, training log, training state
and ``TRAINED`` marker, byte for byte -- writes its ``config.yaml`` with the ``protocol`` changes
applied, and evaluates it there (:func:`lrpg.experiments.train.execute_run`, which finds the run
trained and only evaluates it). The sources are never written to, so a committed result stays
what it was, and ``lrpg report DST`` gives the tables under the other protocol, e.g. with
sampled instead of greedy actions (``--set protocol.deterministic=false``).

Only ``protocol.*`` may change: anything else would describe another training than the one the
copied model had. Like a sweep, it resumes: a destination run already evaluated with the same
config is skipped, one with another config is refused, and one whose copied files no longer
match the source is refused as well. Nothing is unpickled (models are read as weights,
:func:`~lrpg.experiments.train.load_model`).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from lrpg.experiments.rundir import (
    CONFIG_FILE,
    PROGRESS_FILE,
    TRAINED_MARKER,
    TRAINING_STATE_FILE,
    RunDir,
    atomic_write_yaml,
    config_record,
    runs_under,
)


def protocol_changes(overrides: Iterable[str]) -> dict[str, Any]:
    """The ``protocol`` section changes of ``protocol.KEY=VALUE`` overrides.

    :raises ValueError: for an override outside ``protocol`` (it would change the training).
    """
    from lrpg.experiments.config import parse_override, set_path

    changes: dict[str, Any] = {}
    for text in overrides:
        algo, path, value = parse_override(text)
        if algo is not None or path[0] != "protocol":
            raise ValueError(
                f"override {text!r}: lrpg reevaluate changes only the evaluation protocol "
                "(protocol.KEY=VALUE); the models were trained with the rest of their config"
            )
        set_path(changes, path[1:], value)
    if not changes:
        raise ValueError("lrpg reevaluate needs at least one --set protocol.KEY=VALUE")
    return changes


def _trained_runs(sources: Sequence[Path]) -> list[RunDir]:
    runs = runs_under(sources, ("trained", "done"))
    if not runs:
        raise ValueError(f"no trained runs under {[str(s) for s in sources]}")
    names = [run.path.name for run in runs]
    if len(set(names)) != len(names):
        raise ValueError("two source runs share a name; reevaluate one sweep per --out")
    return runs


def _copied_files(run: RunDir) -> list[str]:
    """The files a trained run's ``TRAINED`` marker vouches for, and its training records."""
    marker = json.loads((run.path / TRAINED_MARKER).read_text())
    files = list(marker.get("files", {})) if isinstance(marker, dict) else []
    for name in files:  # a marker from elsewhere must not steer the copy out of the run
        if not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name:
            raise ValueError(
                f"{str(run.path / TRAINED_MARKER)!r} lists {name!r}, not a file name in the run"
            )
    extra = [TRAINED_MARKER, PROGRESS_FILE, TRAINING_STATE_FILE]
    return list(dict.fromkeys([*files, *extra]))


def reevaluate(
    sources: Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    overrides: Iterable[str],
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Evaluate every trained run of ``sources`` again under the changed protocol into ``out``.

    :returns: one status summary per run (:func:`~lrpg.experiments.train.execute_run`'s).
    :raises ValueError: on an override outside ``protocol``, an invalid resulting config, a
        source run whose model files do not match its ``TRAINED`` marker, or a destination run
        that holds another config or other files.
    """
    from lrpg.experiments.config import deep_merge
    from lrpg.experiments.run_config import RunConfig
    from lrpg.experiments.train import execute_run

    changes = protocol_changes(overrides)
    runs = _trained_runs([Path(s) for s in sources])
    out_dir = Path(out)
    plans = []
    for run in runs:  # everything is checked before anything is written
        names = _copied_files(run)
        if problems := run.damaged(TRAINED_MARKER):
            raise ValueError(f"{str(run.path)!r}: {'; '.join(problems)}; not re-evaluated")
        try:
            config = RunConfig.from_dict(deep_merge(run.read_config(), {"protocol": changes}))
        except ValueError as error:
            raise ValueError(f"{str(run.path)!r} with the protocol changes: {error}") from None
        plans.append((run, config, out_dir / run.path.name, names))
    results = []
    for run, config, target, names in plans:
        files = [name for name in names if (run.path / name).exists()]
        if (target / CONFIG_FILE).exists():
            differing = [
                name
                for name in files
                if not (target / name).exists()
                or (target / name).read_bytes() != (run.path / name).read_bytes()
            ]
            if differing:
                raise ValueError(
                    f"{str(target)!r} holds other files than {str(run.path)!r} ({differing}); "
                    "use another --out"
                )
        else:
            target.mkdir(parents=True, exist_ok=True)
            for name in files:
                shutil.copy2(run.path / name, target / name)
            atomic_write_yaml(target / CONFIG_FILE, config_record(config))
        results.append(execute_run(config, target, progress=progress))
    return results
