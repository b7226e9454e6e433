"""One run end to end: build the algorithm from a run config, train, save, evaluate.

:func:`execute_run` is what every backend (the CLI's ``lrpg train``, the local process pool and
Ray) calls. It is resumable: a finished run is skipped, a trained one is only evaluated, and an
interrupted one is archived and started again (see :mod:`lrpg.experiments.rundir`).

A trained model is read back by :func:`load_model` without unpickling anything: the model is
rebuilt from the validated config and only its weights are read (:mod:`~lrpg.experiments.
artifacts`). ``trust=True`` uses SB3's own ``load`` instead, which executes code stored in the
zip; it is for runs written before this format, from a source the user trusts.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lrpg.experiments.methods import get_method
from lrpg.experiments.run_config import RunConfig, as_run_config
from lrpg.experiments.rundir import (
    DONE_MARKER,
    EVALUATION_FILE,
    MODEL_FILE,
    MONITOR_DIR,
    TENSORBOARD_DIR,
    TRAINED_MARKER,
    TRAINING_STATE_FILE,
    VECNORMALIZE_FILE,
    RunDir,
    atomic_save,
    atomic_write_json,
)


def _resolve_class(name: str, kind: str) -> type:
    """Map a class name in a YAML file to the class (``MiniGridCNN``, ``ReLU``, ``Adam``)."""
    import torch

    from lrpg import nets

    namespaces = {
        "features_extractor_class": [nets],
        "activation_fn": [torch.nn],
        "optimizer_class": [torch.optim],
    }[kind]
    for namespace in namespaces:
        value = getattr(namespace, name, None)
        if isinstance(value, type):
            return value
    raise ValueError(
        f"policy_kwargs.{kind}: {name!r} is not a class in {[n.__name__ for n in namespaces]}"
    )


def policy_kwargs_from_config(policy_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` with class names replaced by classes."""
    resolved = dict(policy_kwargs)
    for key in ("features_extractor_class", "activation_fn", "optimizer_class"):
        if key in resolved:
            resolved[key] = _resolve_class(resolved[key], key)
    return resolved


def sb3_kwargs(config: RunConfig, action_space: Any = None) -> dict[str, Any]:
    """The SB3 constructor keyword arguments of a run config (without env and policy): the run's
    own keys dropped, class names, ``"lin_<x>"`` schedules and ``action_noise`` built
    (:func:`lrpg.experiments.sb3_arguments.constructor_kwargs`; ``action_noise`` needs the
    environment's ``action_space``)."""
    from lrpg.experiments.sb3_arguments import constructor_kwargs

    hyperparams = {k: v for k, v in config.hyperparams.items() if k != "policy"}
    kwargs = constructor_kwargs(hyperparams, config.algo, action_space)
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = policy_kwargs_from_config(kwargs["policy_kwargs"])
    return kwargs


def make_train_env(config: RunConfig, run_path: str | os.PathLike[str] | None) -> Any:
    """The training environment: ``n_envs`` copies seeded from the run's seed, with Monitor
    CSVs under ``monitor/``, the rewards scaled above them (:class:`~lrpg.envs.ScaledReward`)
    and VecNormalize when the config asks for them; each copy records its current episode
    (:class:`~lrpg.experiments.replay.EpisodeReplay`) for the checkpoints.

    The environments' own observations pass SB3's ``VecCheckNan`` (below VecNormalize, whose
    clipping would hide an infinity): a NaN or infinite observation stops training with an
    error that says it came from the environment, not deep inside the policy's distribution.
    """
    from stable_baselines3.common.vec_env import VecCheckNan, VecNormalize

    from lrpg.envs import ScaledReward, make_vec_env
    from lrpg.experiments.replay import replay_wrapper

    monitor_dir = None if run_path is None else str(Path(run_path) / MONITOR_DIR)
    venv = VecCheckNan(
        make_vec_env(
            config.env_id,
            n_envs=config.n_envs,
            seed=config.seed,
            monitor_dir=monitor_dir,
            # a checkpoint can rebuild a Box2D episode by replaying it (BipedalWalker's episodes
            # each run in a new copy so that the replay is exact)
            wrapper=replay_wrapper(config.env_id),
        ),
        raise_exception=True,
        check_inf=True,
    )
    if config.reward_scale != 1.0:
        venv = ScaledReward(venv, config.reward_scale)
    normalize = config.normalize
    if normalize:
        venv = VecNormalize(venv, **(normalize if isinstance(normalize, dict) else {}))
    return venv


def build_model(
    config: RunConfig,
    env: Any,
    tensorboard_log: str | None = None,
    verbose: int = 0,
    device: str | None = None,
) -> Any:
    """Instantiate the run's algorithm on ``env`` (the table's hyperparameters, the method's
    robustness settings, the run's seed) on ``device`` (default: ``hyperparams.device`` or
    ``cpu``)."""
    spec = get_method(config.method)
    cls = spec.algorithm_class()
    return cls(
        config.policy,
        env,
        seed=config.seed,
        verbose=verbose,
        tensorboard_log=tensorboard_log,
        device=device or config.device,
        **sb3_kwargs(config, env.action_space),
        **spec.algorithm_kwargs(config.method_options, config.noise),
    )


def check_buildable(config: RunConfig | Mapping[str, Any]) -> None:
    """Validate ``config`` and build everything a run builds from it, writing nothing: the
    algorithm on its training environment, the optimizer's arguments, the evaluation kernels
    and attacks. A value only SB3 or torch would refuse is refused here, before a run directory
    exists, with the run and the error named.

    :raises ValueError: the first problem.
    """
    import inspect

    import torch

    from lrpg.experiments.protocol import build_perturbation

    if isinstance(config, RunConfig):
        config.validate()  # it may have been changed in place
    config = as_run_config(config)
    where = f"{config.method} on {config.env_id}"
    policy_kwargs = policy_kwargs_from_config(config.hyperparams.get("policy_kwargs", {}))
    optimizer = policy_kwargs.get("optimizer_class", torch.optim.Adam)
    accepted = set(inspect.signature(optimizer.__init__).parameters) - {"self", "params"}
    unknown = set(policy_kwargs.get("optimizer_kwargs", {})) - accepted
    if unknown:
        raise ValueError(
            f"{where}: policy_kwargs.optimizer_kwargs: {sorted(unknown)} are not arguments of "
            f"{optimizer.__name__}; expected a subset of {sorted(accepted)}"
        )
    if config.device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"{where}: 'device' is {config.device!r} but torch sees no CUDA device")
    for name in config.protocol.conditions:
        try:
            build_perturbation(name, config.noise, config.protocol)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{where}: protocol.conditions: {name!r}: {error}") from None
    env = make_train_env(config, None)
    try:
        model = build_model(config, env, device="cpu")
    except Exception as error:
        raise ValueError(
            f"{where}: the config does not build ({type(error).__name__}: {error}); nothing "
            "was written"
        ) from None
    finally:
        env.close()
    if config.trainer == "jax":
        from lrpg.experiments.jax_trainer import check_jax_config

        check_jax_config(config, model)


def trained_files(config: RunConfig) -> tuple[str, ...]:
    """The files :func:`train` writes and the ``TRAINED`` marker vouches for."""
    files = (MODEL_FILE, TRAINING_STATE_FILE)
    return (*files, VECNORMALIZE_FILE) if config.normalize else files


def train(
    config: RunConfig, run: RunDir, progress: bool = False, resume: bool = False
) -> dict[str, Any]:
    """Train the run's agent and save model.zip, training_state.json (+ vecnormalize.npz)
    atomically.

    Every ``hyperparams.checkpoint_fraction`` of the steps (default 0.1) a checkpoint is
    written to ``checkpoint/`` (:mod:`~lrpg.experiments.checkpoint`); with ``resume`` the run
    continues from its latest checkpoint (``learn(..., reset_num_timesteps=False)``) and ends
    with the weights the uninterrupted run ends with. The SB3 logger writes ``progress.csv`` and
    TensorBoard files into the run directory.

    :returns: ``{"train_seconds": wall time, "train_seconds_total": the same summed over
        every process that trained the run (None when it resumed from a checkpoint that
        predates the record), "train_cpu_seconds": this process's CPU time,
        "device": the torch device, "resumed_at": the step resumed from (0: from scratch),
        "checkpoints": the steps checkpointed, "trained_on": the machines that trained it, in
        pieces (:func:`lrpg.experiments.checkpoint.trained_on_so_far`)}`` (times of this process
        only; with one torch thread the CPU time is what the run takes on an idle core).
    """
    if config.trainer == "jax":  # same files, written by the JAX loop
        from lrpg.experiments.jax_trainer import train_jax

        return train_jax(config, run, progress=progress)
    import torch
    from stable_baselines3.common.logger import Logger, make_output_format

    from lrpg.experiments.checkpoint import (
        DEFAULT_CHECKPOINT_FRACTION,
        Checkpointer,
        checkpoint_train_seconds,
        checkpoint_trained_on,
        latest_checkpoint,
        load_checkpoint,
        restore_logs,
        trained_on_so_far,
    )
    from lrpg.experiments.curves import CurveEvaluator
    from lrpg.experiments.progress import STEPS_FILE, StepsReporter

    torch.set_num_threads(1)
    total = config.n_timesteps
    env = make_train_env(config, run.path)
    try:
        model = build_model(config, env)
        model.set_logger(
            Logger(
                str(run.path),
                [
                    make_output_format("csv", str(run.path)),
                    make_output_format("tensorboard", str(run.path / TENSORBOARD_DIR)),
                ],
            )
        )
        resumed_at = 0
        earlier_seconds: float | None = 0.0  # training time before this process (None: unknown)
        earlier_machines: list[dict[str, Any]] | None = []  # likewise, the machines
        if resume:
            checkpoint = latest_checkpoint(run.path)
            if checkpoint is None:
                raise ValueError(f"run {str(run.path)!r} holds no complete checkpoint to resume")
            resumed_at = load_checkpoint(model, checkpoint, config.seed)
            earlier_seconds = checkpoint_train_seconds(checkpoint)
            earlier_machines = checkpoint_trained_on(checkpoint)
            restore_logs(checkpoint, run.path, model)
        trained_on = trained_on_so_far(earlier_machines, resumed_at)
        checkpointer = Checkpointer(
            model,
            run.path,
            total,
            config.hyperparams.get("checkpoint_fraction", DEFAULT_CHECKPOINT_FRACTION),
            before_write=run.check_lock,
            earlier_seconds=earlier_seconds,
            trained_on=trained_on,
        )
        checkpointer.install()
        start, cpu_start = time.perf_counter(), time.process_time()
        model.learn(
            total_timesteps=total - resumed_at,
            callback=[
                StepsReporter(run.path / STEPS_FILE, total),  # the sweep's progress bar
                CurveEvaluator(config, run.path, total),  # curves.csv: robustness as it develops
            ],
            reset_num_timesteps=not resume,
            progress_bar=progress,
        )
        checkpointer.uninstall()
        elapsed = {
            "train_seconds": time.perf_counter() - start,
            "train_seconds_total": checkpointer.train_seconds(),
            "train_cpu_seconds": time.process_time() - cpu_start,
            "device": str(model.device),
            "resumed_at": resumed_at,
            "checkpoints": checkpointer.written,
            "trained_on": trained_on,
        }
        from lrpg.experiments.artifacts import save_vecnormalize, write_training_state

        atomic_save(run.model_path, lambda path: model.save(path))
        write_training_state(model, run.training_state_path)
        if config.normalize:
            save_vecnormalize(model.get_vec_normalize_env(), run.vecnormalize_path)
        model.logger.close()
    finally:
        env.close()
    return elapsed


def load_model(config: RunConfig | Mapping[str, Any], run: RunDir, trust: bool = False) -> Any:
    """A run's trained model (on CPU), read back without unpickling anything.

    The model is built from ``config`` (a :class:`RunConfig`, or the mapping of a run's
    ``config.yaml``, validated here) on a fresh environment, its
    weights are read from ``model.zip``'s ``*.pth`` members (``torch.load(weights_only=True)``)
    and its counters and lexicographic state from ``training_state.json``; the zip's ``data``
    member, a pickle, is never opened.

    :param trust: load with SB3's ``<Algorithm>.load`` instead, which unpickles ``data`` and so
        runs any code stored in the zip: only for files from a source you trust (runs written
        before ``training_state.json`` existed load either way).
    :raises ValueError: naming the file that cannot be read or does not fit the config.
    """
    config = as_run_config(config)
    if trust:
        cls = get_method(config.method).algorithm_class()
        return cls.load(str(run.model_path), device="cpu")
    from lrpg.envs import make_vec_env
    from lrpg.experiments.artifacts import load_weights, read_training_state

    env = make_vec_env(config.env_id, n_envs=1, seed=config.seed)
    try:
        model = build_model(config, env, device="cpu")  # evaluation on the CPU, where trained
    finally:
        env.close()
    load_weights(model, run.model_path)
    read_training_state(model, run.training_state_path)
    return model


def execute_run(
    config: RunConfig | Mapping[str, Any],
    run_path: str | os.PathLike[str],
    progress: bool = False,
    trust: bool = False,
) -> dict[str, Any]:
    """Train (unless trained) and evaluate (unless done) one run; return a status summary.

    Safe to call again after a crash at any point: only complete files are ever in place, and
    the ``DONE`` marker is written last. Nothing is unpickled unless ``trust`` (see
    :func:`load_model`).
    """
    config = as_run_config(config)
    run = RunDir(run_path)
    if run.state == "new":
        check_buildable(config)  # before the run directory exists
    with run.locked():
        return _execute_locked(config, run, progress, trust)


def _execute_locked(
    config: RunConfig, run: RunDir, progress: bool, trust: bool = False
) -> dict[str, Any]:
    from lrpg.experiments.protocol import evaluate_agent

    state = run.claim(config, verify_model=not trust)
    summary: dict[str, Any] = {"run": str(run.path), "resumed_from": state}
    if run.notes:
        summary["repaired"] = list(run.notes)
    if state == "done":
        return {**summary, "status": "skipped"}
    if state in ("new", "checkpoint"):
        from lrpg.experiments.checkpoint import remove_checkpoints

        timing = train(config, run, progress=progress, resume=state == "checkpoint")
        summary.update(timing)
        run.mark(TRAINED_MARKER, timing, files=trained_files(config))
        remove_checkpoints(run.path)
    import torch

    torch.set_num_threads(1)
    model = load_model(config, run, trust=trust)
    start, cpu_start = time.perf_counter(), time.process_time()
    evaluation = evaluate_agent(model, config, run.path, progress=progress, trust=trust)
    timing = {
        "eval_seconds": time.perf_counter() - start,
        "eval_cpu_seconds": time.process_time() - cpu_start,
    }
    summary.update(timing)
    atomic_write_json(run.evaluation_path, evaluation)
    run.mark(DONE_MARKER, timing, files=(EVALUATION_FILE,))
    return {**summary, "status": "completed"}


__all__ = ["build_model", "execute_run", "load_model", "sb3_kwargs", "train"]
