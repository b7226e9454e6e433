"""``--trainer jax``: the runs of the experiments layer trained by :mod:`lrpg.jax.onpolicy`.

A run config with ``hyperparams.trainer: jax`` (``lrpg train/sweep --trainer jax``; absent means
``sb3``) is trained in JAX and written into the same run directory the SB3 path writes:
``config.yaml``, ``model.zip`` (the JAX agent exported into the SB3 model the config builds, by
:func:`lrpg.jax.export.to_sb3`, so that :func:`lrpg.experiments.train.load_model` reads it back
without unpickling and the evaluation protocol runs unchanged on the real ``minigrid``
environments), ``training_state.json``, ``progress.csv`` (SB3's logger columns, one row per
rollout: ``time/total_timesteps``, ``rollout/ep_rew_mean``, ``train/*``: what
:func:`lrpg.experiments.report.learning_curves` reads) and the ``TRAINED`` marker; evaluation
then writes ``evaluation.json`` and ``DONE`` as for any run.

The seeds of one table cell (a method variant on an environment) train in one compiled program
(``vmap`` over the seeds, :func:`train_cell`); a sweep trains each cell that has an untrained
run (:func:`train_sweep_cells`), all of its untrained runs at once, and then evaluates every
run as usual. A cell whose runs are all ``TRAINED`` is skipped; runs of a cell interrupted
before their ``TRAINED`` marker are archived (as any interrupted run) and trained again
together, unless every one of them holds a checkpoint of the cell
(:mod:`lrpg.experiments.jax_checkpoint`, written after every compiled call): then the cell
resumes from it and computes exactly the updates the uninterrupted cell computes.

Supported: PPO, A2C, their LRPG variants (``lr_*``, K_T and K_D) and SA-PPO (``sa_ppo_k*``) on
the JAX MiniGrid environments (:data:`lrpg.jax.minigrid.ENV_IDS`) without VecNormalize. SAC and
every other environment are refused by :func:`check_jax_config` before anything is written.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from lrpg.experiments.checkpoint import train_seconds_so_far, trained_on_so_far
from lrpg.experiments.jax_checkpoint import (
    jax_checkpoint_info,
    read_jax_checkpoint,
    restored_metrics,
    restored_state,
    resume_point,
    write_cell_checkpoints,
)
from lrpg.experiments.methods import get_method
from lrpg.experiments.run_config import RunConfig
from lrpg.experiments.rundir import (
    PROGRESS_FILE,
    TRAINED_MARKER,
    RunDir,
    atomic_save,
    atomic_write_text,
)

#: the trainers a run config may name (``hyperparams.trainer``; absent: ``sb3``)
TRAINERS: tuple[str, ...] = ("sb3", "jax")

#: rollouts per compiled call (a ``lax.scan`` over updates); progress is reported between calls
CHUNK_UPDATES = 10

#: seconds the first call of each compiled program of a cell (a chunk length, with or without
#: SA-PPO's attack) may take before it counts as hung; later calls of it may take
#: ``HANG_FACTOR`` times its slowest call so far, but never less than ``MIN_HANG_S``
FIRST_CALL_HANG_S = 900.0
HANG_FACTOR = 20.0
MIN_HANG_S = 120.0

#: a call past its time limit counts as hung only if this process used less than this fraction
#: of one core over the last window: the wedge of docs/jax.md ("The hang on the CPU") leaves
#: every XLA thread idle, while a call that is merely slow (a loaded machine: the first SA-PPO
#: chunk of a resumed cell took over 900 s at a load of 10 on 2 cores) keeps computing
HUNG_CPU_FRACTION = 0.02

#: seconds over which a call past its time limit is watched again before it counts as hung
BUSY_RECHECK_S = 120.0

#: how often a hung call is dispatched again in the same process before the cell fails. 0: in
#: the one case measured (the batched-QR deadlock of docs/jax.md, since fixed) the re-dispatched
#: call wedged too, so the cell fails at once with an error that says to run the command again
#: (a fresh process); finished cells are kept
HANG_RETRIES = 0


class XLAHangError(RuntimeError):
    """A compiled call's result never arrived (docs/jax.md, "The hang on the CPU")."""


def wait_until_ready(
    leaves: Sequence[Any],
    timeout_s: float,
    poll_s: float = 0.05,
    recheck_s: float = BUSY_RECHECK_S,
    hung_cpu_fraction: float = HUNG_CPU_FRACTION,
    cpu_clock: Callable[[], float] = time.process_time,
) -> bool:
    """Whether every array in ``leaves`` became ready before the call counted as hung
    (polling ``is_ready()``, so a wedged XLA computation cannot block the caller forever).

    A call counts as hung once ``timeout_s`` have passed *and* this process used less than
    ``hung_cpu_fraction`` of one core (``cpu_clock``: every thread's CPU time) since the last
    check; while it keeps computing it is watched again every ``recheck_s`` seconds. So a slow
    call on a loaded machine is waited for, and a wedge, which uses no CPU, is still caught: at
    the time limit when it wedged early, else within two rechecks of wedging. On a GPU, where
    the host mostly waits while the device computes, the time limit should decide alone, as
    before (not measured: no GPU was lent).

    Leaves without ``is_ready`` (typed PRNG key arrays) are skipped: the outputs of one compiled
    call become ready together, so the other leaves decide.
    """
    arrays = [leaf for leaf in leaves if hasattr(leaf, "is_ready")]
    since, cpu_since = time.monotonic(), cpu_clock()
    deadline = since + timeout_s
    while not all(leaf.is_ready() for leaf in arrays):
        now = time.monotonic()
        if now > deadline:
            cpu_now = cpu_clock()
            if cpu_now - cpu_since < hung_cpu_fraction * (now - since):
                return False
            since, cpu_since, deadline = now, cpu_now, now + recheck_s
        time.sleep(poll_s)
    return True


def run_guarded(
    call: Any, state: Any, timeout_s: float, retries: int = HANG_RETRIES, wait: Any = None
) -> tuple[Any, Any]:
    """``call(state)`` with a watchdog: if its result is not ready within ``timeout_s``, the
    same call is dispatched again from the same ``state`` (a pure function of it, so the retry
    gives exactly the result the first call would have), up to ``retries`` times.

    This guards against a wedge of XLA's CPU runtime: the result never arrives while every XLA
    thread sits idle (so :func:`wait_until_ready` waits on while the process keeps using CPU).
    The one cause found (jaxlib's batched QR deadlocking XLA's thread pool, docs/jax.md) is
    avoided by :meth:`lrpg.jax.onpolicy.OnPolicy.init_seeds`; the watchdog stays
    so that another such wedge fails the cell with a message naming the problem instead of
    waiting forever. A new dispatch in the same process did not help in the one case tried,
    hence ``retries=0`` by default.

    :raises XLAHangError: when every attempt timed out.
    """
    import jax

    wait = wait_until_ready if wait is None else wait
    for attempt in range(retries + 1):
        new_state, metrics = call(state)
        if wait(jax.tree.leaves((new_state, metrics)), timeout_s):
            return new_state, metrics
        then = "dispatching it again" if attempt < retries else "giving up"
        print(
            f"warning: a compiled JAX call made no progress (no result after {timeout_s:.0f} s "
            f"and no CPU used at the last check; attempt {attempt + 1} of {retries + 1}); "
            f"{then} (docs/jax.md)",
            flush=True,
        )
    raise XLAHangError(
        f"a compiled JAX call made no progress (no result after {timeout_s:.0f} s and no CPU "
        f"used), {retries + 1} times; "
        "run the same command again (finished cells are kept; docs/jax.md, 'The hang on the CPU')"
    )


def check_jax_config(config: RunConfig, model: Any = None) -> Any:
    """Refuse a run the JAX trainer cannot train, with a message naming the reason; writes
    nothing. Returns its :class:`lrpg.jax.onpolicy.TrainConfig`.

    :param model: the SB3 model the config builds (built here on the training environment when
        omitted).
    :raises ValueError: the method, the environment or a hyperparameter is not supported, or
        JAX is not installed.
    """
    where = f"--trainer jax: {config.method} on {config.env_id}"
    spec = get_method(config.method)
    if spec.algo not in ("ppo", "a2c"):
        raise ValueError(
            f"{where}: the JAX trainer trains PPO, A2C, their LRPG variants and SA-PPO, not "
            f"{spec.algo.upper()} ({config.method!r}); use --trainer sb3"
        )
    try:
        import jax  # noqa: F401

        from lrpg.jax.minigrid import ENV_IDS
    except ImportError:
        raise ValueError(
            f"{where}: JAX is not installed; install the extra (pip install 'lrpg[jax]')"
        ) from None
    if config.env_id not in ENV_IDS:
        raise ValueError(
            f"{where}: the JAX trainer has only the MiniGrid environments {list(ENV_IDS)}, "
            f"not {config.env_id!r}; use --trainer sb3"
        )
    if config.normalize:
        raise ValueError(f"{where}: 'normalize' (VecNormalize) is not supported by the JAX trainer")
    from lrpg.experiments.sb3_arguments import schedule_arguments

    for key in schedule_arguments(spec.algo):
        if isinstance(config.hyperparams.get(key), str):
            raise ValueError(
                f"{where}: {key!r} is a schedule ({config.hyperparams[key]!r}); the JAX "
                "trainer takes constant values only; use --trainer sb3"
            )
    from lrpg.experiments.train import build_model, make_train_env
    from lrpg.jax.export import network_of
    from lrpg.jax.onpolicy import TrainConfig

    env = None
    try:
        if model is None:
            env = make_train_env(config, None)
            model = build_model(config, env, device="cpu")
        network_of(model)
        return TrainConfig.from_sb3(model, config.env_id, config.n_timesteps)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    finally:
        if env is not None:
            env.close()


def _cell_key(config: RunConfig) -> str:
    """Runs that differ only in their seed form one cell."""
    import json

    return json.dumps({k: v for k, v in config.as_dict().items() if k != "seed"}, sort_keys=True)


def progress_csv(metrics: Any, index: int, train_config: Any) -> str:
    """SB3's ``progress.csv`` of seed ``index``: one row per rollout (empty ``ep_rew_mean``
    before an episode ended, as SB3's logger leaves it). LRPG (``train_config.robust``) adds
    ``train/robust_loss``, ``train/lambda`` and ``train/k1_hat``; SA-PPO (``train_config.sa``)
    ``train/sa_kl`` and ``train/sa_eps`` (empty while the regulariser is off, as SAPPO logs
    them) and ``train/sa_weight`` (kappa, 0 while off)."""
    import numpy as np

    robust = train_config.robust is not None
    sa_kappa = None if train_config.sa is None else train_config.sa.kappa

    loss = metrics.loss
    columns: dict[str, Any] = {
        "time/iterations": np.arange(1, metrics.num_timesteps.shape[0] + 1),
        "time/total_timesteps": metrics.num_timesteps[:, index],
        "rollout/ep_rew_mean": metrics.ep_rew_mean[:, index],
        "train/policy_gradient_loss": loss.policy_loss[:, index],
        "train/value_loss": loss.value_loss[:, index],
        "train/entropy_loss": loss.entropy_loss[:, index],
        "train/approx_kl": loss.approx_kl[:, index],
        "train/clip_fraction": loss.clip_fraction[:, index],
        "train/grad_norm": metrics.grad_norm[:, index],
    }
    if robust:
        columns["train/robust_loss"] = loss.robust_loss[:, index]
        columns["train/lambda"] = metrics.lam[:, index]
        columns["train/k1_hat"] = metrics.k1_hat[:, index]
    if sa_kappa is not None:
        on = np.asarray(metrics.sa_eps[:, index]) > 0.0
        columns["train/sa_kl"] = np.where(on, loss.robust_loss[:, index], np.nan)
        columns["train/sa_eps"] = np.where(on, metrics.sa_eps[:, index], np.nan)
        columns["train/sa_weight"] = np.where(on, sa_kappa, 0.0)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in zip(*(np.asarray(v).tolist() for v in columns.values()), strict=True):
        writer.writerow(_cell_text(v) for v in row)
    return buffer.getvalue()


def checkpoint_progress_csv(run: RunDir) -> str | None:
    """The ``progress.csv`` an unfinished JAX run's checkpoint holds so far: the rows of every
    update up to its ``updates_done``, as :func:`train_cell` will write them when the cell ends
    (the metrics are the same arrays). For reading the learning curve of a cell still in
    training (``benchmarks/training_log_at.py --in-training``); None when the run has no JAX
    checkpoint (an SB3 run, a finished one, or one that has not reached its first).

    :raises ValueError: when the run's config is not one the JAX trainer trains, or the
        checkpoint's metrics do not fit this version's per-update metrics.
    """
    import jax

    from lrpg.jax.losses import LossInfo
    from lrpg.jax.onpolicy import Metrics

    checkpoint = read_jax_checkpoint(run.path)
    if checkpoint is None:
        return None
    train_config = check_jax_config(RunConfig.from_dict(run.read_config()))
    blank = Metrics(*[0] * len(Metrics._fields))
    tree = jax.tree.structure(blank._replace(loss=LossInfo(*[0] * len(LossInfo._fields))))
    if tree.num_leaves != len(checkpoint["metrics"]):
        raise ValueError(
            f"{run.path}: the checkpoint holds {len(checkpoint['metrics'])} metrics per update, "
            f"this version logs {tree.num_leaves}"
        )
    return progress_csv(restored_metrics(tree, [checkpoint]), 0, train_config)


def training_log_csv(run: RunDir) -> str | None:
    """A run's training log as ``progress.csv`` text, finished or in training: the file once
    the run is trained (``TRAINED`` or ``DONE``; any trainer), else the rows its JAX checkpoint
    holds so far (:func:`checkpoint_progress_csv`); None when it has neither yet. For the
    benchmark scripts that read learning curves of cells still in training
    (``benchmarks/training_log_at.py``, ``benchmarks/first_difference.py``).

    :raises ValueError: for a trained run without ``progress.csv``, and as
        :func:`checkpoint_progress_csv` does for a run in training.
    """
    if run.state in ("trained", "done"):
        log = run.file(PROGRESS_FILE)
        if not log.is_file():
            raise ValueError(f"{run.path} is trained but has no {PROGRESS_FILE}: no training log")
        return log.read_text()
    return checkpoint_progress_csv(run)


def _cell_text(value: Any) -> str:
    """A CSV cell: floats exactly (``repr``), NaN as an empty cell (SB3's missing value)."""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def train_cell(
    configs: Sequence[RunConfig], runs: Sequence[RunDir], progress: bool = False
) -> list[dict[str, Any]]:
    """Train the runs of one cell (configs equal but for the seed) in one compiled program and
    write each run's ``model.zip``, ``training_state.json`` and ``progress.csv`` (atomically).
    The caller holds the runs' locks, has claimed them and writes ``TRAINED``.

    :returns: per run, the timing the ``TRAINED`` marker records: ``train_seconds`` (this
        process's wall time for the cell, compilation included), ``train_seconds_total`` (the
        same summed over every process that trained the cell, read from its checkpoints; None
        when it resumed from a checkpoint that predates the record), ``compile_seconds``,
        ``train_cpu_seconds`` (this process, the whole cell), ``device`` (JAX's),
        ``trainer``, ``resumed_at``, ``checkpoints``, ``cell_seeds``, ``trained_on`` (the
        machines that trained it, in pieces: :func:`lrpg.experiments.checkpoint.trained_on_so_far`).
    """
    import jax
    import numpy as np

    from lrpg.experiments.artifacts import write_training_state
    from lrpg.experiments.train import build_model, make_train_env
    from lrpg.jax.onpolicy import OnPolicy, chunk_plan, run_updates

    if not configs or len(configs) != len(runs):
        raise ValueError("train_cell needs one run directory per config, at least one")
    if len({_cell_key(c) for c in configs}) != 1:
        raise ValueError("train_cell: the configs of a cell may differ only in their seed")
    seeds = [c.seed for c in configs]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"train_cell: repeated seeds {seeds}")
    start, cpu_start = time.perf_counter(), time.process_time()
    env = make_train_env(configs[0], None)
    try:
        model = build_model(configs[0], env, device="cpu")
        train_config = check_jax_config(configs[0], model)
        trainer = OnPolicy(train_config)
        per_update = train_config.n_steps * train_config.n_envs
        n_updates = -(-train_config.total_timesteps // per_update)

        compile_start = time.perf_counter()
        state = trainer.init_seeds(seeds)
        # a chunk inside SA-PPO's warm-up runs without the attack (the same updates, cheaper)
        programs = chunk_plan(trainer, n_updates, CHUNK_UPDATES)
        boundaries = list(np.cumsum([0, *(length for length, _ in programs)]))
        run = jax.jit(functools.partial(run_updates, trainer), static_argnums=(1, 2))
        compiled = {
            program: run.lower(state, *program).compile() for program in sorted(set(programs))
        }
        compile_seconds = time.perf_counter() - compile_start
        metrics_tree = compiled[programs[0]].out_tree.children()[1]
        history: list[Any] = []
        done = 0
        checkpoints = resume_point(runs, seeds)
        earlier_seconds: float | None = 0.0  # training time before this process (None: unknown)
        earlier_machines: list[dict[str, Any]] | None = []  # likewise, the machines
        if checkpoints is not None:  # the same chunks from here on: the same updates
            state = restored_state(state, checkpoints)
            done = checkpoints[0]["updates_done"]
            history.append(restored_metrics(metrics_tree, checkpoints))
            earlier_seconds = checkpoints[0]["train_seconds"]
            earlier_machines = checkpoints[0]["trained_on"]
        trained_on = trained_on_so_far(earlier_machines, done * per_update)
        bar = _bar(n_updates * per_update, progress, f"jax x{len(seeds)}")
        bar.update(done * per_update)
        slowest: dict[tuple[int, bool], float] = {}  # per program: a warm-up chunk is quicker
        written: list[int] = []  # the steps of the checkpoints this call wrote
        if done not in boundaries:
            raise ValueError(f"a JAX checkpoint at update {done} is not at a chunk boundary")
        for program in programs[boundaries.index(done) :]:
            length = program[0]
            timeout = (
                max(MIN_HANG_S, HANG_FACTOR * slowest[program])
                if program in slowest
                else FIRST_CALL_HANG_S
            )
            call_start = time.perf_counter()
            state, metrics = run_guarded(compiled[program], state, timeout)
            history.append(jax.device_get(metrics))
            elapsed = time.perf_counter() - call_start
            slowest[program] = max(slowest.get(program, 0.0), elapsed)
            done += length
            write_cell_checkpoints(
                runs,
                seeds,
                state,
                history,
                done,
                train_seconds_so_far(earlier_seconds, start),
                trained_on,
            )
            written.append(int(done * per_update))
            bar.update(length * per_update)
        bar.close()
        resumed_at = 0 if checkpoints is None else checkpoints[0]["updates_done"] * per_update
        metrics = jax.tree.map(lambda *m: np.concatenate(m), *history)
        train_seconds = time.perf_counter() - start
        total_seconds = train_seconds_so_far(earlier_seconds, start)
        cpu_seconds = time.process_time() - cpu_start
        device = str(jax.devices()[0])
        state = jax.device_get(state)
        timings = []
        for index, (config, run_dir) in enumerate(zip(configs, runs, strict=True)):
            model = _exported_model(config, env, trainer, state, index, n_updates)
            run_dir.check_lock()
            atomic_save(run_dir.model_path, lambda path, m=model: m.save(path))
            write_training_state(model, run_dir.training_state_path)
            atomic_write_text(
                run_dir.file(PROGRESS_FILE),
                progress_csv(metrics, index, train_config),
            )
            timings.append(
                {
                    "trainer": "jax",
                    "train_seconds": train_seconds,
                    "train_seconds_total": total_seconds,
                    "compile_seconds": compile_seconds,
                    "train_cpu_seconds": cpu_seconds,
                    "device": device,
                    "resumed_at": resumed_at,
                    "checkpoints": written,
                    "cell_seeds": seeds,
                    "trained_on": trained_on,
                }
            )
    finally:
        env.close()
    return timings


def _exported_model(
    config: RunConfig, env: Any, trainer: Any, state: Any, index: int, n_updates: int
) -> Any:
    """Agent ``index`` of a cell's training ``state`` (on the host, a leading seed axis) after
    ``n_updates`` rollouts, exported into the SB3 model ``config`` builds
    (:func:`lrpg.jax.export.to_sb3`)."""
    import jax

    from lrpg.experiments.train import build_model
    from lrpg.jax.export import to_sb3

    agent = jax.tree.map(lambda x: x[index], state)
    model = build_model(config, env, device="cpu")
    lex = agent.lex if hasattr(model, "lexicographic_state") else None
    to_sb3(trainer.net, agent.params, model, lexicographic=lex)
    model.num_timesteps = int(agent.num_timesteps)
    model._n_updates = n_updates * trainer.config.epochs
    return model


def checkpoint_models(runs: Sequence[RunDir]) -> list[Any]:
    """The agents of a JAX cell as they stand at the runs' latest checkpoint, as the SB3 models
    their configs build (what ``model.zip`` would hold had the cell stopped there), in the
    order of ``runs``. For scoring a cell part way through its training under the evaluation
    protocol (``benchmarks/robustness_over_training.py``, which reads the checkpoints a long
    run committed along the way); a cell's last checkpoint gives its trained models.

    :raises ValueError: when the runs are not one cell, the config is not one the JAX trainer
        trains, or they hold no checkpoints of this cell at one common update.
    """
    from lrpg.experiments.train import make_train_env
    from lrpg.jax.onpolicy import OnPolicy

    if not runs:
        raise ValueError("checkpoint_models needs at least one run")
    configs = [RunConfig.from_dict(run.read_config()) for run in runs]
    if len({_cell_key(c) for c in configs}) != 1:
        raise ValueError("checkpoint_models: the runs' configs may differ only in their seed")
    seeds = [c.seed for c in configs]
    latest = jax_checkpoint_info(runs[0].path)  # its cell; resume_point loads the arrays
    if latest is None:
        raise ValueError(f"checkpoint_models: {str(runs[0].path)!r} holds no JAX checkpoint")
    if sorted(latest["cell_seeds"]) != sorted(seeds):
        raise ValueError(
            f"checkpoint_models: the runs' seeds {seeds} are not their cell's, "
            f"{latest['cell_seeds']} (pass every run of the cell)"
        )
    cell_seeds = latest["cell_seeds"]  # the cell's order, which its checkpoints were cut in
    order = [seeds.index(seed) for seed in cell_seeds]
    checkpoints = resume_point([runs[i] for i in order], cell_seeds)
    if checkpoints is None:
        raise ValueError(
            "checkpoint_models: the runs hold no checkpoints of one cell at a common update"
        )
    import jax

    env = make_train_env(configs[0], None)
    try:
        trainer = OnPolicy(check_jax_config(configs[0]))
        state = jax.device_get(restored_state(trainer.init_seeds(cell_seeds), checkpoints))
        done = checkpoints[0]["updates_done"]
        models = {
            seed: _exported_model(configs[i], env, trainer, state, position, done)
            for position, (seed, i) in enumerate(zip(cell_seeds, order, strict=True))
        }
    finally:
        env.close()
    return [models[seed] for seed in seeds]


def _bar(total: int, progress: bool, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="step", disable=not progress)


def train_jax(config: RunConfig, run: RunDir, progress: bool = False) -> dict[str, Any]:
    """One run trained by the JAX trainer (a cell of one seed); what ``train`` returns."""
    return train_cell([config], [run], progress=progress)[0]


def train_sweep_cells(
    planned: Sequence[tuple[Path, RunConfig]], progress: bool = False
) -> dict[str, dict[str, Any]]:
    """Train every cell of a sweep's ``--trainer jax`` runs that has an untrained run.

    A run needs training when it is ``new`` or ``partial`` (interrupted: archived by
    :meth:`RunDir.claim`), or its model files no longer match ``TRAINED``. The cell's runs that
    need training are locked, claimed and trained together; each gets ``TRAINED``. Evaluation is
    left to the sweep's backend.

    :returns: run path -> a ``failed`` result, for the runs of cells that failed (the others
        are ready to be evaluated).
    """
    from lrpg.experiments.checkpoint import remove_checkpoints
    from lrpg.experiments.train import trained_files

    cells: dict[str, list[tuple[RunDir, RunConfig]]] = {}
    for path, config in planned:
        if config.trainer != "jax":
            continue
        run = RunDir(path)
        state = run.state
        if state in ("new", "partial") or (
            state in ("trained", "done") and run.damaged(TRAINED_MARKER)
        ):
            cells.setdefault(_cell_key(config), []).append((run, config))
    failures: dict[str, dict[str, Any]] = {}
    for members in cells.values():
        try:
            with contextlib.ExitStack() as stack:
                todo = []
                for run, config in members:
                    stack.enter_context(run.locked())
                    if run.claim(config) in ("new", "partial", "checkpoint"):
                        todo.append((run, config))
                if not todo:
                    continue
                timings = train_cell(
                    [config for _, config in todo], [run for run, _ in todo], progress
                )
                for (run, config), timing in zip(todo, timings, strict=True):
                    run.mark(TRAINED_MARKER, timing, files=trained_files(config))
                    remove_checkpoints(run.path)
        except Exception as error:  # report and carry on with the other cells
            import traceback

            for run, _ in members:
                failures[str(run.path)] = {
                    "run": str(run.path),
                    "status": "failed",
                    "error": f"{type(error).__name__}: {error}",
                    "traceback": traceback.format_exc(),
                }
    return failures


__all__ = [
    "TRAINERS",
    "check_jax_config",
    "train_cell",
    "train_jax",
    "train_sweep_cells",
]
