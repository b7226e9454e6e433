"""A cell's scores under the evaluation protocol part way through its training, from the
checkpoints a long JAX run committed along the way: for statements on when in training a
cell's robustness changed in results/README.md::

    .venv/bin/python benchmarks/robustness_over_training.py \\
        results/table1-lavagap-ppo-paper-6m --method ppo \\
        --commits 4561a5a edde194 d116bd2 2c1d555 0ba817e 17a233e 760d0ba \\
        --out results/table1-lavagap-ppo-paper-6m-over-training/ppo

For each commit the method's runs of the folder are taken from git (``git archive``: their
``config.yaml``, ``checkpoint/`` and, once finished, ``evaluation.json``) into a scratch
directory. Runs that hold a checkpoint of their cell are turned into the SB3 models they were
at that update (:func:`lrpg.experiments.jax_trainer.checkpoint_models`) and scored under their
own config's protocol (:func:`lrpg.experiments.protocol.evaluate_agent`, the function
``lrpg evaluate`` runs, so the same episode seeds and attacks); runs that are finished at that
commit give the scores their committed ``evaluation.json`` holds (the trained model's).

Written into ``--out``, each after every commit (a rerun skips the commits ``scores.csv``
already holds, so a stopped run goes on where it stopped):

* ``scores.csv``: commit, updates_done (empty for finished runs), num_timesteps, seed,
  condition, score (the agent's mean return over the condition's episodes);
* ``summary.csv``: per step and condition (every commit ``scores.csv`` holds, so a later
  commit can be added by naming it alone) the report's statistics of the agents' scores
  (:func:`lrpg.experiments.report.statistics.summarize`: median with its 95% bootstrap
  interval, std, IQM with its interval), with the commit they came from;
* ``robustness_over_training.png``: the median and IQM per condition against training steps.
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import pandas as pd
import yaml

from lrpg.experiments.jax_checkpoint import jax_checkpoint_info
from lrpg.experiments.jax_trainer import checkpoint_models
from lrpg.experiments.methods import get_method
from lrpg.experiments.protocol import evaluate_agent
from lrpg.experiments.report.plots import save_figure
from lrpg.experiments.report.statistics import summarize
from lrpg.experiments.run_config import RunConfig
from lrpg.experiments.rundir import RunDir

SCORE_COLUMNS = ["commit", "updates_done", "num_timesteps", "seed", "condition", "score"]
# updates_done is empty for finished runs: a nullable integer, so it is not written as 280.0
SCORE_DTYPES = {"commit": str, "updates_done": "Int64"}
RUN_FILES = ("config.yaml", "evaluation.json", "training_state.json", "checkpoint")


def git(*args: str) -> bytes:
    """The output of a git command run in the current directory (a checkout of the repo)."""
    return subprocess.run(["git", *args], check=True, capture_output=True).stdout


def runs_at(commit: str, folder: str, method: str, scratch: Path) -> list[RunDir]:
    """The method's runs of ``folder`` as they are at ``commit``, unpacked under ``scratch``.

    :raises ValueError: when the folder holds no run of the method at that commit.
    """
    names = git("ls-tree", "--name-only", f"{commit}:{folder}").decode().split()
    names = sorted(n for n in names if f"__{method}__s" in n)
    if not names:
        raise ValueError(f"{folder!r} holds no run of {method!r} at {commit}")
    listed = git("ls-tree", "-r", "--name-only", commit, "--", folder).decode().split()
    wanted = [
        path
        for path in listed
        if any(path.startswith(f"{folder}/{n}/{part}") for n in names for part in RUN_FILES)
    ]
    with tarfile.open(fileobj=io.BytesIO(git("archive", commit, "--", *wanted))) as tar:
        tar.extractall(scratch, filter="data")
    runs = [RunDir(scratch / folder / name) for name in names]
    return sorted(runs, key=lambda run: RunConfig.from_dict(run.read_config()).seed)


def env_of(commit: str, folder: str, method: str) -> str:
    """The environment id in the config of the method's first run of ``folder`` at ``commit``
    (read from git, nothing unpacked)."""
    names = git("ls-tree", "--name-only", f"{commit}:{folder}").decode().split()
    name = min(n for n in names if f"__{method}__s" in n)
    config = yaml.safe_load(git("show", f"{commit}:{folder}/{name}/config.yaml"))
    return RunConfig.from_dict(config).env_id


def scores_at(commit: str, runs: list[RunDir]) -> list[dict[str, object]]:
    """Every agent's score per condition at ``commit``: from the runs' checkpoints (scored
    here) or, for finished runs, from their ``evaluation.json``.

    :raises ValueError: when some runs are finished and others are not.
    """
    finished = [(run.path / "evaluation.json").exists() for run in runs]
    if any(finished) and not all(finished):
        raise ValueError(f"at {commit} some of the runs are finished and others are not")
    configs = [RunConfig.from_dict(run.read_config()) for run in runs]
    if all(finished):
        evaluations = [run.read_evaluation() for run in runs]
        steps = [json.loads(run.training_state_path.read_text())["num_timesteps"] for run in runs]
        updates = [None] * len(runs)
    else:
        models = checkpoint_models(runs)
        evaluations = [
            evaluate_agent(model, config, run.path)
            for model, config, run in zip(models, configs, runs, strict=True)
        ]
        steps = [model.num_timesteps for model in models]
        updates = [jax_checkpoint_info(run.path)["updates_done"] for run in runs]
    rows = []
    for config, evaluation, step, update in zip(configs, evaluations, steps, updates, strict=True):
        for condition, data in evaluation["conditions"].items():
            rows.append(
                {
                    "commit": commit,
                    "updates_done": update,
                    "num_timesteps": int(step),
                    "seed": config.seed,
                    "condition": condition,
                    "score": sum(data["returns"]) / len(data["returns"]),
                }
            )
    return rows


def summary_of(scores: pd.DataFrame, env_id: str, method: str) -> pd.DataFrame:
    """The report's statistics of the agents' scores, per step and condition."""
    spec = get_method(method)
    frames = []
    for (commit, step), group in scores.groupby(["commit", "num_timesteps"], sort=False):
        episodes = group.rename(columns={"score": "return"}).assign(
            env_id=env_id, method=method, column=spec.column, algo=spec.algo, episode=0
        )
        stats = summarize(episodes)
        keep = ["condition", "n_agents", "median", "median_low", "median_high", "std"]
        keep += ["iqm", "iqm_low", "iqm_high"]
        frames.append(stats[keep].assign(num_timesteps=step, commit=commit))
    summary = pd.concat(frames, ignore_index=True)
    order = {condition: i for i, condition in enumerate(scores["condition"].unique())}
    summary = summary.sort_values(
        ["num_timesteps", "condition"], key=lambda c: c.map(order) if c.name == "condition" else c
    )
    return summary[["num_timesteps", "commit", *summary.columns[:-2]]]


def plot(summary: pd.DataFrame, title: str, out: Path) -> Path:
    """Median (solid) and IQM with its 95% interval (shaded) per condition against steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lrpg.experiments.paper import condition_label

    fig, ax = plt.subplots(figsize=(8.5, 4.5))
    for i, (condition, group) in enumerate(summary.groupby("condition", sort=False)):
        group = group.sort_values("num_timesteps")
        color = f"C{i % 10}"
        steps = group["num_timesteps"]
        ax.plot(steps, group["median"], "o-", color=color, label=condition_label(condition))
        ax.plot(steps, group["iqm"], ":", color=color)
        ax.fill_between(steps, group["iqm_low"], group["iqm_high"], color=color, alpha=0.15)
    ax.set_xlabel("training timesteps")
    ax.set_ylabel("score (median: solid; IQM, 95% interval: dotted, shaded)")
    ax.set_title(title)
    # outside the axes: once the intervals are wide, no corner inside is free of lines
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1))
    return save_figure(fig, out, "robustness_over_training")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", help="a results folder, relative to the repository root")
    parser.add_argument("--method", required=True, help="the runs' method, e.g. ppo")
    parser.add_argument("--commits", nargs="+", required=True)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)  # as `lrpg evaluate` scores agents (execute_run): the same numbers
    folder = args.folder.rstrip("/")
    args.out.mkdir(parents=True, exist_ok=True)
    scores_path = args.out / "scores.csv"
    scores = (
        # round_trip: the scores as they were written, so a rerun's summary is the first one's
        pd.read_csv(scores_path, dtype=SCORE_DTYPES, float_precision="round_trip")
        if scores_path.exists()
        else pd.DataFrame(columns=SCORE_COLUMNS).astype(SCORE_DTYPES)
    )
    commits = [git("rev-parse", "--short", c).decode().strip() for c in args.commits]
    for commit in commits:
        if commit in set(scores["commit"]):
            print(f"{commit}: already scored", file=sys.stderr)
            continue
        with tempfile.TemporaryDirectory() as scratch:
            runs = runs_at(commit, folder, args.method, Path(scratch))
            print(f"{commit}: scoring {len(runs)} agents", file=sys.stderr, flush=True)
            rows = pd.DataFrame(scores_at(commit, runs), columns=SCORE_COLUMNS)
        rows = rows.astype(SCORE_DTYPES)
        scores = rows if scores.empty else pd.concat([scores, rows], ignore_index=True)
        scores.to_csv(scores_path, index=False)
        print(f"{commit}: step {int(rows['num_timesteps'].iloc[0])} written", file=sys.stderr)
    # every commit scored into this folder, not only those named now: the summary and plot
    # always describe the whole of scores.csv (an earlier run's commits included)
    env_id = env_of(commits[-1], folder, args.method)
    summary = summary_of(scores, env_id, args.method)
    summary.to_csv(args.out / "summary.csv", index=False)
    plot(summary, f"{env_id}, {args.method}: scores along training", args.out)
    print(summary.round(2).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
