"""Whether two runs' trained policies are equal to the bit: the tensors of ``policy.pth`` in
their ``model.zip`` (read as plain tensors, nothing unpickled beyond torch's weights-only load).

Used for the check in docs/results.md that the `quick` demo's new agents come from the machine,
not the code: PPO seed 0 trained by two commits on one machine, e.g.::

    git worktree add --detach /tmp/old dbed507
    PYTHONPATH=/tmp/old/src .venv/bin/lrpg train --method ppo --env MiniGrid-LavaGapS6-v0 \\
        --seed 0 --preset quick --set protocol.conditions=[clean] --run-dir /tmp/a --no-progress
    .venv/bin/lrpg train --method ppo --env MiniGrid-LavaGapS6-v0 --seed 0 --preset quick \\
        --set protocol.conditions=[clean] --run-dir /tmp/b --no-progress
    .venv/bin/python benchmarks/compare_weights.py /tmp/a /tmp/b

(add ``--set n_timesteps=8192`` or ``30720`` to both for the shorter comparisons).
"""

from __future__ import annotations

import argparse
import io
import zipfile
from pathlib import Path

import torch


def policy_tensors(run: Path) -> dict[str, torch.Tensor]:
    """The tensors of ``policy.pth`` in the run's ``model.zip``, by name."""
    with zipfile.ZipFile(run / "model.zip") as archive:
        return torch.load(io.BytesIO(archive.read("policy.pth")), weights_only=True)


def equal_to_the_bit(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    """Whether ``a`` and ``b`` hold the same tensor names with equal values, dtypes and shapes."""
    return a.keys() == b.keys() and all(
        a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]) for k in a
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_a", type=Path)
    parser.add_argument("run_b", type=Path)
    args = parser.parse_args()
    a, b = policy_tensors(args.run_a), policy_tensors(args.run_b)
    same = equal_to_the_bit(a, b)
    print(f"{len(a)} tensors; equal to the bit: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
