"""Benchmark: the paper's whole evaluation protocol on one MiniGrid agent, batched vs looped.

Evaluates one PPO agent (MiniGridCNN, Table 2) on MiniGrid-LavaGapS6-v0 under the six
conditions of Table 4 -- clean, T1 (uniform, bound 2), T2 (Gaussian, std 0.5) and the KL attack
T_adv at eps 0.5, 1 and 2 -- with 50 episodes each, twice, side by side in one run:

* batched: ``lrpg.evaluate`` on a 50-env VecEnv (every condition in one wave of 50 episodes);
* loop: the same ``lrpg.evaluate`` on a 1-env VecEnv, i.e. one episode at a time;
* protocol: ``lrpg.evaluate_protocol`` on a 300-env VecEnv, all six conditions side by side,
  the three attack radii in one batched call per step.

Both see the same 50 episodes (seeds 0..49); the clean returns must agree exactly, which the
script checks. The agent is trained first (``--train-steps`` of PPO with 16 envs; the default
150k steps, about 2 minutes on one core, give a policy that solves LavaGap in about 12 steps),
and cached in ``--model`` so that reruns time the same agent. The speed-up depends on the
episode lengths: a wave costs as many sequential policy (and attack) calls as its longest
episode, the loop as many as all episodes together. Run by hand::

    .venv/bin/python benchmarks/bench_evaluation.py
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch
from stable_baselines3 import PPO

from lrpg.disturbances import evaluation_protocol
from lrpg.envs import make_vec_env
from lrpg.evaluation import evaluate, evaluate_protocol
from lrpg.nets import minigrid_policy_kwargs

ENV_ID = "MiniGrid-LavaGapS6-v0"


def run_protocol(model: PPO, n_envs: int, n_episodes: int, seed: int) -> tuple[dict, float, float]:
    """Evaluate every condition; return the results by condition (wall and process CPU
    seconds in ``info``) and the total wall and CPU seconds."""
    venv = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed)
    results, start, cpu_start = {}, time.perf_counter(), time.process_time()
    for name, perturbation in evaluation_protocol(ENV_ID).items():
        t0, c0 = time.perf_counter(), time.process_time()
        results[name] = evaluate(model, venv, perturbation, n_episodes=n_episodes, seed=seed)
        results[name].info["seconds"] = time.perf_counter() - t0
        results[name].info["cpu"] = time.process_time() - c0
    total, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    venv.close()
    return results, total, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train-steps", type=int, default=150_000)
    parser.add_argument("--model", default="/tmp/lrpg_bench_lavagap_ppo_150k.zip")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)

    if os.path.exists(args.model):
        model = PPO.load(args.model, device="cpu")
        print(f"loaded {args.model}")
    else:
        train_env = make_vec_env(ENV_ID, n_envs=16, seed=args.seed)
        model = PPO(
            "MlpPolicy",
            train_env,
            policy_kwargs=minigrid_policy_kwargs(),
            n_steps=64,
            batch_size=256,
            learning_rate=1e-3,
            ent_coef=0.01,
            seed=args.seed,
            device="cpu",
        )
        t0 = time.perf_counter()
        model.learn(args.train_steps)
        model.save(args.model)
        print(f"trained PPO for {args.train_steps} steps in {time.perf_counter() - t0:.1f} s")

    batched, t_batched, c_batched = run_protocol(model, args.episodes, args.episodes, args.seed)
    looped, t_looped, c_looped = run_protocol(model, 1, args.episodes, args.seed)
    np.testing.assert_array_equal(batched["clean"].returns, looped["clean"].returns)
    t0, c0 = time.perf_counter(), time.process_time()
    together = evaluate_protocol(
        model,
        lambda n: make_vec_env(ENV_ID, n_envs=n, seed=args.seed),
        evaluation_protocol(ENV_ID),
        n_episodes=args.episodes,
        seed=args.seed,
    )
    t_together, c_together = time.perf_counter() - t0, time.process_time() - c0
    for name in ("clean", "T1", "T2"):  # identical to the batched per-condition runs
        np.testing.assert_array_equal(together[name].returns, batched[name].returns)

    print(
        f"\nmachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"torch threads 1, load average {os.getloadavg()[0]:.2f} at the end"
    )
    print(
        "\n| condition | mean return (batched / loop) | mean length | longest | "
        "batched wall s (CPU s) | loop wall s (CPU s) | ratio wall (CPU) |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in batched:
        b, lp = batched[name], looped[name]
        print(
            f"| {name} | {b.mean:.3f} / {lp.mean:.3f} | {b.mean_length:.1f} | {b.lengths.max()} | "
            f"{b.info['seconds']:.2f} ({b.info['cpu']:.2f}) | "
            f"{lp.info['seconds']:.2f} ({lp.info['cpu']:.2f}) | "
            f"{lp.info['seconds'] / b.info['seconds']:.1f}x ({lp.info['cpu'] / b.info['cpu']:.1f}x) |"
        )
    print(
        f"| **whole protocol** | | | | {t_batched:.2f} ({c_batched:.2f}) | "
        f"{t_looped:.2f} ({c_looped:.2f}) | "
        f"**{t_looped / t_batched:.1f}x ({c_looped / c_batched:.1f}x)** |"
    )
    print(
        f"\nevaluate_protocol (all conditions at once): {t_together:.2f} s ({c_together:.2f} CPU s), "
        f"**{t_looped / t_together:.1f}x ({c_looped / c_together:.1f}x)** faster than the loop; "
        "mean returns " + ", ".join(f"{name} {r.mean:.3f}" for name, r in together.items())
    )


if __name__ == "__main__":
    main()
