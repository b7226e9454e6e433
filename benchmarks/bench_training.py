"""Training throughput of the LRPG algorithms against their SB3 parents, side by side in one run.

Measures environment steps per second of ``learn()`` for

* MiniGrid-LavaGapS6-v0 (Table 6 / Table 3 hyperparameters, MiniGrid CNN): PPO, LRPPO(K_T^u)
  with eq. 7's gradient (``gradient="clean"``, the default) and with the authors' direction
  (``gradient="disturbed"``, what the experiments train with), each also with the joint pass over
  ``[x, y]`` switched off ("2 passes", ``joint_pass_max_batch = 0``), SAPPO(kappa=1) and A2C,
  LRA2C(K_T^u), LRA2C(K_D);
* LunarLanderContinuous (the SAC table's hyperparameters, VecNormalize): SAC, LRSAC(K_T^u);

with the robust term active for every measured step (``warmup_fraction=0``) and one torch
thread. The machine may be shared and its speed drifts, so the timings are paired: every round
times the group's baseline, then one other model, then the baseline again (``B e1 B e2 B ...``,
in an order rotated from round to round); a model's ratio in a round is its speed over the mean
of the two baseline runs around it, and the table gives the median over rounds. Process CPU
time is reported beside wall-clock time; it is less sensitive to other processes.

Usage::

    .venv/bin/python benchmarks/bench_training.py            # the full measurement (~8 min on a busy 2-core machine)
    .venv/bin/python benchmarks/bench_training.py --quick    # a smoke run (~1 min)
    .venv/bin/python benchmarks/bench_training.py --groups sac --rounds 5 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import torch as th

LAVAGAP = "MiniGrid-LavaGapS6-v0"
LUNAR = "LunarLanderContinuous"


@dataclass
class Entry:
    """One model of a group: how to build it and what it measured."""

    name: str
    build: Callable[[], Any]
    baseline: str | None = None
    model: Any = None
    wall: list[float] = field(default_factory=list)  # steps/s of every timed run
    cpu: list[float] = field(default_factory=list)
    paired_wall: list[float] = field(default_factory=list)  # ratio to the baseline, per round
    paired_cpu: list[float] = field(default_factory=list)


def _hyperparams(algo: str, env_id: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(run settings, SB3 keyword arguments)`` of the paper's table for ``algo`` on ``env_id``."""
    from lrpg.experiments.config import algo_table
    from lrpg.experiments.train import sb3_kwargs

    hyperparams = algo_table(algo)[env_id]
    return hyperparams, sb3_kwargs({"hyperparams": hyperparams})


def _env(env_id: str, hyperparams: dict[str, Any], seed: int) -> Any:
    from lrpg.envs import make_vec_env

    return make_vec_env(
        env_id,
        n_envs=hyperparams.get("n_envs", 1),
        seed=seed,
        normalize=hyperparams.get("normalize", False),
    )


def ppo_group(seed: int) -> list[Entry]:
    from stable_baselines3 import PPO

    from lrpg.algorithms.ppo import LRPPO
    from lrpg.algorithms.sappo import SAPPO
    from lrpg.disturbances import design_kernel
    from lrpg.experiments.paper import PAPER_UNIFORM_BOUNDS
    from lrpg.objectives import KT

    hp, kwargs = _hyperparams("ppo", LAVAGAP)
    common = dict(seed=seed, device="cpu", **kwargs)
    no_warmup = {"warmup_fraction": 0.0}
    bound = PAPER_UNIFORM_BOUNDS["LavaGap"]

    def lrppo(gradient: Literal["clean", "disturbed"], joint: bool = True) -> Any:
        model = LRPPO(
            "MlpPolicy",
            _env(LAVAGAP, hp, seed),
            robustness=KT(design_kernel(LAVAGAP, "uniform"), gradient=gradient),
            lexicographic=no_warmup,
            **common,
        )
        if not joint:  # the two-pass comparison
            model.joint_pass_max_batch = 0
        return model

    return [
        Entry("PPO", lambda: PPO("MlpPolicy", _env(LAVAGAP, hp, seed), **common)),
        Entry("LRPPO(K_T^u)", lambda: lrppo("clean"), baseline="PPO"),
        Entry("LRPPO(K_T^u, disturbed)", lambda: lrppo("disturbed"), baseline="PPO"),
        Entry("LRPPO(K_T^u), 2 passes", lambda: lrppo("clean", joint=False), baseline="PPO"),
        Entry(
            "LRPPO(K_T^u, disturbed), 2 passes",
            lambda: lrppo("disturbed", joint=False),
            baseline="PPO",
        ),
        Entry(
            "SAPPO(kappa=1)",
            lambda: SAPPO(
                "MlpPolicy",
                _env(LAVAGAP, hp, seed),
                kappa=1.0,
                attack_eps=bound,
                warmup_fraction=0.0,
                **common,
            ),
            baseline="PPO",
        ),
    ]


def a2c_group(seed: int) -> list[Entry]:
    from stable_baselines3 import A2C

    from lrpg.algorithms.a2c import LRA2C
    from lrpg.disturbances import design_kernel
    from lrpg.objectives import KD, KT

    hp, kwargs = _hyperparams("a2c", LAVAGAP)
    common = dict(seed=seed, device="cpu", **kwargs)

    def lra2c(objective: type[KT] | type[KD]) -> Any:
        return LRA2C(
            "MlpPolicy",
            _env(LAVAGAP, hp, seed),
            robustness=objective(design_kernel(LAVAGAP, "uniform")),
            lexicographic={"warmup_fraction": 0.0},
            **common,
        )

    return [
        Entry("A2C", lambda: A2C("MlpPolicy", _env(LAVAGAP, hp, seed), **common)),
        Entry("LRA2C(K_T^u)", lambda: lra2c(KT), baseline="A2C"),
        Entry("LRA2C(K_D)", lambda: lra2c(KD), baseline="A2C"),
    ]


def sac_group(seed: int) -> list[Entry]:
    from stable_baselines3 import SAC

    from lrpg.algorithms.sac import LRSAC
    from lrpg.disturbances import design_kernel
    from lrpg.objectives import KT

    hp, kwargs = _hyperparams("sac", LUNAR)
    common = dict(seed=seed, device="cpu", **kwargs)
    return [
        Entry("SAC", lambda: SAC("MlpPolicy", _env(LUNAR, hp, seed), **common)),
        Entry(
            "LRSAC(K_T^u)",
            lambda: LRSAC(
                "MlpPolicy",
                _env(LUNAR, hp, seed),
                robustness=KT(design_kernel(LUNAR, "uniform")),
                lexicographic={"warmup_fraction": 0.0},
                **common,
            ),
            baseline="SAC",
        ),
    ]


GROUPS: dict[str, tuple[str, Callable[[int], list[Entry]]]] = {
    "ppo": (LAVAGAP, ppo_group),
    "a2c": (LAVAGAP, a2c_group),
    "sac": (LUNAR, sac_group),
}

#: (warm-up steps, measured steps per round) per group, full and --quick
STEPS = {
    "ppo": ((2048, 2048), (2048, 2048)),
    "a2c": ((1024, 4096), (1024, 2048)),
    "sac": ((300, 300), (150, 150)),
}


def _time(entry: Entry, steps: int, round_no: int) -> tuple[float, float]:
    """One timed ``learn(steps)`` of ``entry``: (steps/s wall, steps/s CPU), also recorded."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    entry.model.learn(steps, reset_num_timesteps=False)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    entry.wall.append(steps / wall)
    entry.cpu.append(steps / cpu)
    print(f"  round {round_no}: {entry.name:<30} {steps / wall:8.1f} steps/s", file=sys.stderr)
    return steps / wall, steps / cpu


def measure(entries: list[Entry], warm: int, steps: int, rounds: int) -> None:
    """Build every model, run ``warm`` steps each, then ``rounds`` rounds of paired timings.

    Every round times the baseline, then one other model, then the baseline again, and so on
    (``B e1 B e2 B ...``, the others in an order rotated from round to round): each model's
    ratio in that round is its speed over the mean of the two baseline runs around it, so the
    machine's drift (on this shared VM, up to 20% between runs seconds apart) largely cancels.
    """
    for entry in entries:
        entry.model = entry.build()
        entry.model.learn(warm)  # SAC: past learning_starts; all: allocation, first rollout
    by_name = {e.name: e for e in entries}
    others = [e for e in entries if e.baseline is not None]
    for r in range(rounds):
        order = others[r % len(others) :] + others[: r % len(others)]
        base = by_name[str(order[0].baseline)]
        before = _time(base, steps, r + 1)
        for entry in order:
            assert by_name[str(entry.baseline)] is base, "one baseline per group"
            speed = _time(entry, steps, r + 1)
            after = _time(base, steps, r + 1)
            entry.paired_wall.append(speed[0] / ((before[0] + after[0]) / 2))
            entry.paired_cpu.append(speed[1] / ((before[1] + after[1]) / 2))
            before = after


def report(results: dict[str, list[Entry]]) -> tuple[str, list[dict[str, Any]]]:
    """The markdown table and the same numbers as records."""
    lines = [
        "| environment | algorithm | steps/s (wall) | steps/s (CPU) | ratio (wall) | ratio range | ratio (CPU) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    records: list[dict[str, Any]] = []
    for group, entries in results.items():
        env_id = GROUPS[group][0]
        for entry in entries:
            record: dict[str, Any] = {
                "env": env_id,
                "algorithm": entry.name,
                "steps_per_s_wall": statistics.median(entry.wall),
                "steps_per_s_cpu": statistics.median(entry.cpu),
                "runs_wall": entry.wall,
            }
            cells = ["—", "—", "—"]
            if entry.baseline is not None:
                wall_ratios, cpu_ratios = entry.paired_wall, entry.paired_cpu
                record.update(
                    baseline=entry.baseline,
                    ratio_wall=statistics.median(wall_ratios),
                    ratio_cpu=statistics.median(cpu_ratios),
                    ratios_wall=wall_ratios,
                    ratios_cpu=cpu_ratios,
                )
                cells = [
                    f"{record['ratio_wall']:.2f}",
                    f"{min(wall_ratios):.2f}–{max(wall_ratios):.2f}",
                    f"{record['ratio_cpu']:.2f}",
                ]
            lines.append(
                f"| {env_id} | {entry.name} | {record['steps_per_s_wall']:.0f} | "
                f"{record['steps_per_s_cpu']:.0f} | {' | '.join(cells)} |"
            )
            records.append(record)
    return "\n".join(lines), records


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--groups", default="ppo,a2c,sac", help="comma-separated subset of ppo,a2c,sac"
    )
    parser.add_argument("--rounds", type=int, default=5, help="paired timing rounds per group")
    parser.add_argument(
        "--models",
        help="'|'-separated subset of the models to time (their baselines are always timed), "
        'e.g. "LRPPO(K_T^u)|LRPPO(K_T^u, disturbed)" (the names contain commas)',
    )
    parser.add_argument("--quick", action="store_true", help="fewer steps: a smoke run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the numbers to this file")
    args = parser.parse_args(argv)
    groups = [g.strip() for g in args.groups.split(",") if g.strip()]
    unknown = set(groups) - set(GROUPS)
    if unknown:
        parser.error(f"--groups: unknown {sorted(unknown)}; expected a subset of {sorted(GROUPS)}")
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")

    wanted = {m.strip() for m in args.models.split("|")} if args.models else set()
    known = {e.name for g in groups for e in GROUPS[g][1](args.seed)}
    if wanted - known:
        parser.error(
            f"--models: unknown {sorted(wanted - known)}; expected some of {sorted(known)}"
        )

    th.set_num_threads(1)
    load_before = os.getloadavg()
    started = time.perf_counter()
    results: dict[str, list[Entry]] = {}
    for group in groups:
        warm, steps = STEPS[group][1 if args.quick else 0]
        print(
            f"{group}: {GROUPS[group][0]}, warm-up {warm}, {args.rounds} x {steps} steps",
            file=sys.stderr,
        )
        entries = GROUPS[group][1](args.seed)
        if wanted:
            entries = [e for e in entries if e.baseline is None or e.name in wanted]
            if all(e.baseline is None for e in entries):
                continue
        measure(entries, warm, steps, args.rounds)
        results[group] = entries
    load_after = os.getloadavg()

    table, records = report(results)
    header = (
        f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}, torch {th.__version__} (1 thread); "
        f"load average (1 min) {load_before[0]:.2f} before, {load_after[0]:.2f} after; "
        f"{args.rounds} paired rounds; {time.perf_counter() - started:.0f} s in all"
    )
    print(header)
    print()
    print(table)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"header": header, "records": records}, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
