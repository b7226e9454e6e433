"""Benchmark: the paper's whole evaluation protocol on one MiniGrid agent, batched vs looped.

Evaluates one PPO agent (MiniGridCNN, Table 2) on MiniGrid-LavaGapS6-v0 under the six
conditions of Table 4 -- clean, T1 (uniform, bound 2), T2 (Gaussian, std 0.5) and the KL attack
T_adv at eps 0.5, 1 and 2 -- with 50 episodes each, twice, side by side in one run:

* batched: ``lrpg.evaluate`` on a 50-env VecEnv (every condition in one wave of 50 episodes);
* loop: the same ``lrpg.evaluate`` on a 1-env VecEnv, i.e. one episode at a time.

Both see the same 50 episodes (seeds 0..49); the clean returns must agree exactly, which the
script checks. The agent is trained briefly first (``--train-steps`` of PPO with 16 envs; the
default 100k steps give a partly trained policy that reaches the goal in some episodes), and
cached in ``--model`` so that reruns time the same agent. Run by hand::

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
from lrpg.evaluation import evaluate
from lrpg.nets import minigrid_policy_kwargs

ENV_ID = "MiniGrid-LavaGapS6-v0"


def run_protocol(model: PPO, n_envs: int, n_episodes: int, seed: int) -> tuple[dict, float]:
    """Evaluate every condition; return the results by condition and the total seconds."""
    venv = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed)
    results, start = {}, time.perf_counter()
    for name, perturbation in evaluation_protocol(ENV_ID).items():
        t0 = time.perf_counter()
        results[name] = evaluate(model, venv, perturbation, n_episodes=n_episodes, seed=seed)
        results[name].info["seconds"] = time.perf_counter() - t0
    total = time.perf_counter() - start
    venv.close()
    return results, total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train-steps", type=int, default=100_000)
    parser.add_argument("--model", default="/tmp/lrpg_bench_lavagap_ppo.zip")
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

    batched, t_batched = run_protocol(model, args.episodes, args.episodes, args.seed)
    looped, t_looped = run_protocol(model, 1, args.episodes, args.seed)
    np.testing.assert_array_equal(batched["clean"].returns, looped["clean"].returns)

    print(
        f"\nmachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"torch threads 1, load average {os.getloadavg()[0]:.2f} at the end"
    )
    print(
        "\n| condition | mean return (batched) | mean return (loop) | mean length | "
        "batched s | loop s | ratio |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in batched:
        b, lp = batched[name], looped[name]
        print(
            f"| {name} | {b.mean:.3f} | {lp.mean:.3f} | {b.mean_length:.1f} | "
            f"{b.info['seconds']:.2f} | {lp.info['seconds']:.2f} | "
            f"{lp.info['seconds'] / b.info['seconds']:.1f}x |"
        )
    print(
        f"| **whole protocol** | | | | {t_batched:.2f} | {t_looped:.2f} | "
        f"**{t_looped / t_batched:.1f}x** |"
    )


if __name__ == "__main__":
    main()
