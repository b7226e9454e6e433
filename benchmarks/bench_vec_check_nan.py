"""What SB3's ``VecCheckNan`` costs per vector step on LavaGap (8 envs), the check that
``LRPPO/LRA2C/LRSAC.learn`` put around the training env. Best of 3 runs of 4000 random steps,
interleaved; quoted in docs/performance.md.

    .venv/bin/python benchmarks/bench_vec_check_nan.py      # ~30 s
"""

from __future__ import annotations

import time

import numpy as np
from stable_baselines3.common.vec_env import VecCheckNan

from lrpg.envs import make_vec_env

ENV_ID = "MiniGrid-LavaGapS6-v0"


def main() -> None:
    plain = make_vec_env(ENV_ID, n_envs=8, seed=0)
    checked = VecCheckNan(make_vec_env(ENV_ID, n_envs=8, seed=0), raise_exception=True)
    for venv in (plain, checked):
        venv.reset()
    actions = np.random.default_rng(0).integers(0, 3, size=(4000, 8))
    best: dict[str, float] = {}
    for _ in range(3):
        for name, venv in (("plain", plain), ("VecCheckNan", checked)):
            start = time.perf_counter()
            for action in actions:
                venv.step(action)
            per_step = (time.perf_counter() - start) / len(actions) * 1e6
            best[name] = min(best.get(name, float("inf")), per_step)
    for name, value in best.items():
        print(f"{name:12s} {value:7.1f} us per 8-env vector step")
    print(f"VecCheckNan adds {best['VecCheckNan'] - best['plain']:.1f} us per vector step")


if __name__ == "__main__":
    main()
