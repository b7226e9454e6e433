"""Sweeps: methods x environments x seeds, run in parallel and resumable.

A sweep directory holds ``sweep.yaml`` (what was asked: preset, methods, environments, seeds,
overrides, tolerances, further method x environment groups) and one run directory per run, named ``<env>__<method>__s<seed>`` (with
the tolerance axis, ``<env>__<method>-tol<tolerance>__s<seed>`` for the lexicographic methods:
:mod:`~lrpg.experiments.tolerances`). Starting a sweep
again in the same directory resumes it: finished runs are skipped, trained ones only evaluated,
interrupted ones archived and restarted. A directory that holds a *different* sweep is refused
(nothing is touched) unless ``allow_changes=True``; then the old ``sweep.yaml`` is kept as
``sweep.<n>.yaml`` and runs whose own config changed are archived to ``_superseded/``.

Backends: ``local`` (a process pool, one run per worker, ``workers`` defaults to the number of
CPU cores) and ``ray`` (one Ray task per run, ``address`` of a cluster or a local instance).
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from lrpg.experiments.config import (
    expand_methods,
    get_preset,
    resolve_run_config,
    validate_sweep,
)
from lrpg.experiments.run_config import RunConfig
from lrpg.experiments.rundir import RunDir, atomic_write_yaml, diff_keys, read_yaml
from lrpg.experiments.tolerances import (
    check_no_tolerance_override,
    run_variants,
    validate_tolerances,
    with_tolerance,
)

SWEEP_FILE = "sweep.yaml"
SUPERSEDED_DIR = "_superseded"


@dataclass
class SweepSpec:
    """What a sweep runs. Empty ``methods``/``envs``/``seeds`` take the preset's."""

    preset: str = "quick"
    methods: list[str] = field(default_factory=list)
    envs: list[str] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    overrides: list[str] = field(default_factory=list)
    #: the tolerance axis: each lexicographic method runs once per tolerance (empty: no axis)
    tolerances: list[float] = field(default_factory=list)
    #: further ``{"methods": [...], "envs": [...]}`` products run besides ``methods x envs``
    #: (the ``paper`` preset's Table 4 beside Table 1); taken from the preset when neither
    #: ``methods`` nor ``envs`` is given
    groups: list[dict[str, list[str]]] = field(default_factory=list)

    def resolved(self) -> SweepSpec:
        """This spec with the preset's defaults filled in and ``sa_ppo`` expanded."""
        preset = get_preset(self.preset)
        methods = list(self.methods or preset.get("methods", []))
        kappas = preset.get("sa_ppo_kappas", [0.1, 1.0, 2.0])
        groups = self.groups
        if not groups and not self.methods and not self.envs:
            groups = preset.get("groups", [])
        spec = SweepSpec(
            preset=self.preset,
            methods=expand_methods(methods, kappas),
            envs=list(self.envs or preset.get("envs", [])),
            seeds=list(self.seeds or preset.get("seeds", [])),
            overrides=list(self.overrides),
            tolerances=validate_tolerances(self.tolerances),
            groups=[_resolve_group(group, kappas, i) for i, group in enumerate(groups)],
        )
        validate_sweep(spec.methods, spec.envs, spec.seeds)
        for group in spec.groups:
            validate_sweep(group["methods"], group["envs"], spec.seeds)
        pairs = spec.pairs()
        repeated = sorted({pair for pair in pairs if pairs.count(pair) > 1})
        if repeated:
            raise ValueError(
                f"groups: (environment, method) pairs {repeated} are planned more than once; "
                "a group must not repeat the main methods x envs nor another group"
            )
        if spec.tolerances:
            check_no_tolerance_override(spec.overrides)
        return spec

    def pairs(self) -> list[tuple[str, str]]:
        """``(environment, method)`` of every planned run family: ``envs x methods`` first,
        then each group's product."""
        pairs = [(env_id, method) for env_id in self.envs for method in self.methods]
        for group in self.groups:
            pairs += [(env_id, method) for env_id in group["envs"] for method in group["methods"]]
        return pairs

    def as_dict(self) -> dict[str, Any]:
        return {
            "preset": self.preset,
            "methods": list(self.methods),
            "envs": list(self.envs),
            "seeds": list(self.seeds),
            "overrides": list(self.overrides),
            # only with the axis, so that sweeps without it keep their sweep.yaml
            **({"tolerances": list(self.tolerances)} if self.tolerances else {}),
            **({"groups": [dict(group) for group in self.groups]} if self.groups else {}),
        }


def _resolve_group(group: Any, kappas: Sequence[float], index: int) -> dict[str, list[str]]:
    """A preset group with ``sa_ppo`` expanded; errors name ``groups[index]``."""
    if (
        not isinstance(group, Mapping)
        or set(group) != {"methods", "envs"}
        or not all(isinstance(group[key], list) for key in group)
    ):
        raise ValueError(
            f"groups[{index}] must be a mapping with exactly 'methods' and 'envs' lists, "
            f"got {group!r}"
        )
    return {
        "methods": expand_methods(group["methods"], kappas),
        "envs": list(group["envs"]),
    }


def run_name(method: str, env_id: str, seed: int) -> str:
    """The run directory's name, ``<env>__<method>__s<seed>`` (CleanRL-style, no timestamp so
    that a restarted sweep finds its runs); a ``/`` of a namespaced id (``lrpg/SignMatch-v0``)
    becomes ``-``, and ``method`` may be a tolerance variant (``lr_ppo_ku-tol0.05``)."""
    return f"{env_id.replace('/', '-')}__{method}__s{seed}"


def plan_runs(spec: SweepSpec) -> list[tuple[str, RunConfig]]:
    """``(run name, resolved run config)`` for every run of a resolved spec; all configs are
    validated here, before anything is written, and each (method, environment) is built once
    as a dry run (:func:`~lrpg.experiments.train.check_buildable`)."""
    from lrpg.experiments.train import check_buildable

    planned = [
        (
            run_name(variant, env_id, seed),
            _resolve_variant(method, env_id, seed, spec, tolerance),
        )
        for env_id, method in spec.pairs()
        for variant, tolerance in run_variants(method, spec.tolerances)
        for seed in spec.seeds
    ]
    built: set[tuple[str, str]] = set()
    for _, config in planned:
        if (config.method, config.env_id) not in built:  # seeds build alike
            check_buildable(config)
            built.add((config.method, config.env_id))
    return planned


def _resolve_variant(
    method: str, env_id: str, seed: int, spec: SweepSpec, tolerance: float | None
) -> RunConfig:
    """The run config of one run; with ``tolerance``, its lexicographic tolerance set."""
    config = resolve_run_config(method, env_id, seed, spec.preset, spec.overrides)
    return config if tolerance is None else with_tolerance(config, tolerance)


def prepare_sweep_dir(
    out: str | os.PathLike[str], spec: SweepSpec, allow_changes: bool = False
) -> list[tuple[Path, RunConfig]]:
    """Validate the whole sweep, check ``out`` against it, write ``sweep.yaml``, return the runs.

    :raises ValueError: a bad config (nothing written), or ``out`` holds a different sweep and
        ``allow_changes`` is False (nothing touched).
    """
    out = Path(out)
    resolved = spec.resolved()
    runs = plan_runs(resolved)
    sweep_file = out / SWEEP_FILE
    record = resolved.as_dict()
    if sweep_file.exists():
        stored = read_yaml(sweep_file)
        if stored != record:
            if not allow_changes:
                raise ValueError(
                    f"{str(out)!r} holds a different sweep (differing: "
                    f"{sorted(diff_keys(stored, record))}); refusing to reuse it. Choose another "
                    "--out, or pass --allow-changes to extend it (finished runs whose config is "
                    "unchanged are kept, others are moved to _superseded/)."
                )
            _archive_sweep_file(out)
    elif out.exists() and any(p for p in out.iterdir() if not p.name.startswith("_")):
        raise ValueError(
            f"{str(out)!r} exists, is not empty and holds no {SWEEP_FILE}; refusing to write "
            "a sweep into it. Choose another --out."
        )
    planned = [(out / name, config) for name, config in runs]
    superseded: list[tuple[str, list[str]]] = []  # (state, differing keys) of each moved run
    for path, config in planned:
        run = RunDir(path)
        stored_run = run.read_config() if run.config_path.exists() else None
        run_record = config.as_dict()
        if stored_run is not None and stored_run != run_record:
            differing = sorted(diff_keys(stored_run, run_record))
            if not allow_changes:
                raise ValueError(
                    f"run {str(path)!r} holds a different config (differing: {differing}); "
                    "refusing to reuse it. Pass --allow-changes to move it to _superseded/."
                )
            superseded.append((run.state, differing))
            run.archive(out / SUPERSEDED_DIR)
    if superseded:
        _tell_superseded(out, superseded)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_yaml(sweep_file, record)
    return planned


def _tell_superseded(out: Path, superseded: Sequence[tuple[str, list[str]]]) -> None:
    """Say on stderr how many runs ``--allow-changes`` moved aside and why: a changed preset or
    override retrains every run it touches, and finished runs among them are the costly
    surprise (a sweep resumed with another ``--preset`` than it was started with)."""
    keys = sorted({key for _, differing in superseded for key in differing})
    finished = sum(state == "done" for state, _ in superseded)
    print(
        f"--allow-changes: moved {len(superseded)} run(s) of {str(out)!r}, {finished} of them "
        f"finished, to {SUPERSEDED_DIR}/ (their config differs: {keys}); they train again",
        file=sys.stderr,
    )


def _archive_sweep_file(out: Path) -> None:
    counter = 1
    while (out / f"sweep.{counter}.yaml").exists():
        counter += 1
    os.replace(out / SWEEP_FILE, out / f"sweep.{counter}.yaml")


def _run_job(config: RunConfig | Mapping[str, Any], path: str, progress: bool) -> dict[str, Any]:
    """A worker's job: one run, errors returned (not raised) so the sweep can go on."""
    import torch

    from lrpg.experiments.train import execute_run

    torch.set_num_threads(1)
    try:
        return execute_run(config, path, progress=progress)
    except Exception as error:  # report and carry on with the other runs
        return {
            "run": path,
            "status": "failed",
            "error": f"{type(error).__name__}: {error}",
            "traceback": traceback.format_exc(),
        }


def run_sweep(
    out: str | os.PathLike[str],
    spec: SweepSpec,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    allow_changes: bool = False,
    progress: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) a sweep in ``out`` and return one status dict per run.

    :param backend: ``local`` (process pool) or ``ray``.
    :param workers: parallel runs for ``local`` (default: CPU cores); ``1`` runs in-process.
    :param address: Ray cluster address (``auto``, ``ray://host:port``); None starts a local
        Ray instance with ``workers`` CPUs.
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"backend={backend!r} is unknown; expected 'local' or 'ray'")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    planned = prepare_sweep_dir(out, spec, allow_changes=allow_changes)
    failed_cells: dict[str, dict[str, Any]] = {}
    if any(config.trainer == "jax" for _, config in planned):
        from lrpg.experiments.jax_trainer import train_sweep_cells

        # --trainer jax: each cell's seeds train together here; the backend only evaluates them
        failed_cells = train_sweep_cells(planned, progress=progress)
        for result in failed_cells.values():
            if on_result is not None:
                on_result(result)
        planned = [(path, config) for path, config in planned if str(path) not in failed_cells]
    # a DONE run whose evaluation.json is damaged is evaluated again (claim() repairs it)
    intact = {str(path) for path, _ in planned if _is_intact(RunDir(path))}
    pending = [(str(path), config) for path, config in planned if str(path) not in intact]
    results = [
        {"run": str(path), "status": "skipped", "resumed_from": "done"}
        for path, _ in planned
        if str(path) in intact
    ]
    runner = _run_ray if backend == "ray" else _run_local
    training = [
        (path, config.n_timesteps)
        for path, config in pending
        if RunDir(path).state in ("new", "partial")
    ]
    with _steps_monitor(training, progress):
        results += runner(
            pending, workers, address, progress, len(planned), len(results), on_result
        )
    return results + list(failed_cells.values())


def _steps_monitor(training: Sequence[tuple[str, int]], progress: bool) -> Any:
    """The steps bar over the runs that train (a no-op context without ``progress``)."""
    import contextlib

    if not progress or not training:
        return contextlib.nullcontext()
    from lrpg.experiments.progress import StepsMonitor

    return StepsMonitor(training, progress)


def _is_intact(run: RunDir) -> bool:
    """Complete, and its ``evaluation.json`` is the one ``DONE`` vouches for."""
    from lrpg.experiments.rundir import DONE_MARKER

    return run.is_complete and not run.damaged(DONE_MARKER)


def _bar(total: int, initial: int, progress: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc="sweep", unit="run", disable=not progress)


def _run_local(
    pending: Sequence[tuple[str, RunConfig]],
    workers: int | None,
    address: str | None,
    progress: bool,
    total: int,
    done: int,
    on_result: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    workers = workers or os.cpu_count() or 1
    results: list[dict[str, Any]] = []
    bar = _bar(total, done, progress)
    try:
        if workers == 1:
            for path, config in pending:
                results.append(_finish(_run_job(config, path, False), bar, on_result))
            return results
        pool = ProcessPoolExecutor(
            max_workers=workers, mp_context=get_context("spawn"), initializer=_ignore_sigint
        )
        try:
            futures = {pool.submit(_run_job, config, path, False) for path, config in pending}
            while futures:
                finished, futures = wait(futures, return_when=FIRST_COMPLETED)
                for future in finished:
                    results.append(_finish(future.result(), bar, on_result))
        except KeyboardInterrupt:
            _stop_pool(pool)
            raise
        pool.shutdown(wait=True)
    finally:
        bar.close()
    return results


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the sweep process, which stops them (:func:`_stop_pool`)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Ctrl-C: start no queued run and stop the running ones at once.

    Their run directories are left without ``TRAINED`` (or ``DONE``) and their locks are released
    by the kernel, so running the sweep again archives and redoes exactly those runs. The
    executor has no public way to stop busy workers, hence its process table.
    """
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10)


def _run_ray(
    pending: Sequence[tuple[str, RunConfig]],
    workers: int | None,
    address: str | None,
    progress: bool,
    total: int,
    done: int,
    on_result: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        init_kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is not None:
            init_kwargs["address"] = address
        else:
            init_kwargs["num_cpus"] = workers or os.cpu_count() or 1
        ray.init(**init_kwargs)
    results: list[dict[str, Any]] = []
    bar = _bar(total, done, progress)
    try:
        remote_job = ray.remote(num_cpus=1)(_run_job)
        # plain data crosses to the cluster's workers (execute_run types it again)
        refs = [remote_job.remote(config.as_dict(), path, False) for path, config in pending]
        try:
            while refs:
                ready, refs = ray.wait(refs, num_returns=1)
                results.append(_finish(ray.get(ready[0]), bar, on_result))
        except KeyboardInterrupt:
            for ref in refs:  # queued runs never start; running ones are stopped
                ray.cancel(ref, force=True)
            raise
    finally:
        bar.close()
        if started_here:
            ray.shutdown()
    return results


def _finish(
    result: dict[str, Any], bar: Any, on_result: Callable[[dict[str, Any]], None] | None
) -> dict[str, Any]:
    bar.update(1)
    if result.get("status") == "failed":
        bar.write(f"run failed: {result['run']}: {result['error']}")
    if on_result is not None:
        on_result(result)
    return result
