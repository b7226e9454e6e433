"""What a new copy per episode costs BipedalWalker (``EpisodeReplay(rebuild=...)``, used so that
checkpoint replays are exact): the time of a reset alone against building a new copy and
resetting it, one after the other in one run. Run by hand::

    .venv/bin/python benchmarks/bench_episode_rebuild.py
"""

from __future__ import annotations

import time

import gymnasium as gym

ENV_ID = "BipedalWalker-v3"
REPEATS = 200


def main() -> int:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(REPEATS):
        env.reset()
    reset_ms = (time.perf_counter() - start) / REPEATS * 1e3
    start = time.perf_counter()
    for _ in range(REPEATS):
        env.close()
        env = gym.make(ENV_ID)
        env.reset()
    rebuild_ms = (time.perf_counter() - start) / REPEATS * 1e3
    print(
        f"{ENV_ID}: reset {reset_ms:.2f} ms; new copy + reset {rebuild_ms:.2f} ms; "
        f"extra per episode {rebuild_ms - reset_ms:.2f} ms"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
