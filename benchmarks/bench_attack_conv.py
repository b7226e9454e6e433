"""Benchmark: one KL attack on the Table 2 CNN with oneDNN (mkldnn) on and off, by batch size.

The measurement behind ``lrpg.disturbances.attacks.NATIVE_CONV_BELOW`` (docs/performance.md,
"Evaluation under the whole protocol"): the attacks switch oneDNN off for CPU batches below
it. Times ``KLAttack(2.0)`` (L2, SGLD, 10 steps) on the agent that
``benchmarks/bench_evaluation.py`` trains and caches (run that first), best of 3 x 10 calls per
setting, with the attacks' own switch disabled (``NATIVE_CONV_BELOW = 0``), and reports whether the two give bit-identical views.
Run by hand::

    .venv/bin/python benchmarks/bench_attack_conv.py
"""

from __future__ import annotations

import argparse
import time
import warnings

import torch
from stable_baselines3 import PPO

from lrpg.disturbances import KLAttack, attacks


def time_attack(attack: KLAttack, policy, x: torch.Tensor, onednn: bool) -> float:
    """Milliseconds per attack, best of 3 x 10 calls."""
    best = float("inf")
    with torch.backends.mkldnn.flags(enabled=onednn):
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(10):
                attack.perturb(x, policy=policy, generator=torch.Generator().manual_seed(0))
            best = min(best, (time.perf_counter() - start) / 10 * 1000)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default="/tmp/lrpg_bench_lavagap_ppo_150k.zip")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", message="TF32")
    torch.set_num_threads(1)
    attacks.NATIVE_CONV_BELOW = 0  # measure the kernels themselves, not the attacks' own choice
    policy = PPO.load(args.model, device="cpu").policy
    attack = KLAttack(2.0)
    print("| batch | oneDNN ms | native ms | oneDNN / native | identical views |")
    print("|---|---|---|---|---|")
    for n in (1, 2, 3, 5, 8, 12, 16, 24, 32, 48, 64, 100, 150):
        x = torch.randint(0, 10, (n, 3, 7, 7), generator=torch.Generator().manual_seed(n)).float()
        views = {}
        for onednn in (True, False):
            with torch.backends.mkldnn.flags(enabled=onednn):
                views[onednn] = attack.perturb(
                    x, policy=policy, generator=torch.Generator().manual_seed(0)
                )
        on, off = time_attack(attack, policy, x, True), time_attack(attack, policy, x, False)
        same = torch.equal(views[True], views[False])
        print(f"| {n} | {on:.2f} | {off:.2f} | {on / off:.2f} | {same} |", flush=True)


if __name__ == "__main__":
    main()
