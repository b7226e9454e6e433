"""The one roll-out loop: a model under several conditions side by side, in waves of episodes.

:func:`~lrpg.evaluation.evaluate` (one condition) and :func:`~lrpg.evaluation.evaluate_protocol`
(all of the paper's conditions) are both :func:`run_conditions`. The VecEnv's slots are split
into one group of ``size`` slots per condition, so the long tails of the conditions' episodes
overlap, and attacks that differ only in their radius (``merge_key``) share one batched call
with a radius per sample (:meth:`KLAttack.perturb_radii`).

What the paper's protocol needs (Section 6, Appendix C), and how:

* the policy's input is disturbed -- ``x~ = perturbation(x)`` -- in the space the policy sees,
  i.e. after every VecEnv wrapper, including VecNormalize (whose statistics are frozen and whose
  reward scaling is switched off, so returns are in the task's units);
* episode ``i`` is always reset with seed ``seed + i``, in every condition, whichever slot runs
  it, so every agent and every condition sees the same episodes (common random numbers);
* each condition's random stream is re-seeded per wave, so for a fixed ``seed`` and group size
  every agent sees the same noise at the same step of the same episode. Random kernels disturb
  a whole group (the noise a slot sees does not depend on which other slots still run); attacks
  only the slots still in their episode (they cost a forward-backward pass per sample and step).
  Merged attacks share one random stream, so their results differ from separate runs (not in
  distribution);
* stochastic action sampling (``deterministic=False``) is seeded per wave, without touching
  torch's global random state.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv
from tqdm.auto import tqdm

from lrpg.disturbances.base import Perturbation
from lrpg.evaluation.results import EvaluationResult, condition_label
from lrpg.evaluation.slots import (
    SlotEnv,
    check_finite,
    check_spaces,
    frozen_normalization,
    seed_next_resets,
    slot_envs,
)


def wave_seed(seed: int, first_episode: int) -> int:
    """Seed of the disturbance stream of the wave starting at ``first_episode``."""
    return int(np.random.SeedSequence([seed, first_episode]).generate_state(1, np.uint64)[0] >> 1)


@contextlib.contextmanager
def seeded_sampling(device: Any, seed: int, enabled: bool) -> Iterator[None]:
    """Seed torch's global stream for stochastic action sampling, restoring it afterwards."""
    if not enabled:
        yield
        return
    device = torch.device(device)
    devices = [device] if device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        yield


def _take(obs: Any, mask: np.ndarray) -> Any:
    """Rows ``mask`` of an observation batch (array or dict of arrays)."""
    if mask.all():
        return obs
    if isinstance(obs, dict):
        return {key: value[mask] for key, value in obs.items()}
    return obs[mask]


class Conditions:
    """The conditions of one run, their slot groups, and the policy inputs they produce."""

    def __init__(self, model: Any, protocol: Mapping[str, Perturbation | None], size: int) -> None:
        if not protocol:
            raise ValueError("protocol must name at least one condition, got an empty mapping")
        self.names = list(protocol)
        self.perturbations = [protocol[name] for name in self.names]
        self.size = size
        self.policy = getattr(model, "policy", None)
        self.device = getattr(model, "device", torch.device("cpu"))
        self.generators = [torch.Generator() for _ in self.names]
        merged: dict[Any, list[int]] = {}
        for c, p in enumerate(self.perturbations):
            if p is not None and not isinstance(p, Perturbation):
                raise ValueError(
                    f"the perturbation of condition {self.names[c]!r} must be a lrpg "
                    f"Perturbation or None, got {type(p).__name__}"
                )
            if p is not None and p.requires_policy:
                if self.policy is None:
                    raise ValueError(f"{p!r} needs model.policy, which the model lacks")
                key = p.merge_key() if hasattr(p, "merge_key") else ("alone", c)
                merged.setdefault(key, []).append(c)
        self.attack_groups = list(merged.values())
        self.all_clean = all(p is None for p in self.perturbations)

    def __len__(self) -> int:
        return len(self.names)

    def slots(self, c: int) -> slice:
        return slice(c * self.size, (c + 1) * self.size)

    def seed_wave(self, noise_seed: int, first: int) -> None:
        for g in self.generators:
            g.manual_seed(wave_seed(noise_seed, first))

    def inputs(self, obs: Any, mask: np.ndarray) -> Any:
        """The policy inputs of the ``mask`` slots (attacks are computed for those only)."""
        if self.all_clean:
            return _take(obs, mask)
        if isinstance(obs, dict):
            raise ValueError("perturbations need array observations, got a dict observation")
        out = obs.astype(np.float32) if not np.issubdtype(obs.dtype, np.floating) else obs.copy()
        for c, p in enumerate(self.perturbations):
            if p is None or p.requires_policy:
                continue
            x = torch.as_tensor(obs[self.slots(c)], device=self.device)
            y = p.perturb(x, generator=self.generators[c])
            check_finite(y, f"the observation disturbed by {p!r}")
            out[self.slots(c)] = y.cpu().numpy()
        for members in self.attack_groups:
            index = np.concatenate(
                [np.flatnonzero(mask[self.slots(c)]) + c * self.size for c in members]
            )
            if index.size == 0:
                continue
            first = self.perturbations[members[0]]
            x = torch.as_tensor(obs[index], device=self.device)
            generator = self.generators[members[0]]
            if len(members) == 1:
                y = first.perturb(x, policy=self.policy, generator=generator)
            else:
                radii = np.concatenate(
                    [
                        np.full(int(mask[self.slots(c)].sum()), self.perturbations[c].eps)
                        for c in members
                    ]
                )
                y = first.perturb_radii(
                    x, torch.as_tensor(radii), policy=self.policy, generator=generator
                )
            check_finite(y, f"the observations disturbed by {first!r}")
            out[index] = y.cpu().numpy()
        return out[mask]


def run_conditions(
    model: Any,
    venv: VecEnv,
    conditions: Conditions,
    n_episodes: int,
    seed: int,
    deterministic: bool,
    perturbation_seed: int | None = None,
    progress_bar: bool = False,
) -> dict[str, EvaluationResult]:
    """Run ``n_episodes`` episodes of every condition; ``venv`` has ``len(conditions) * size``
    slots. The disturbances' streams are seeded from ``perturbation_seed`` (default ``seed``).
    Returns condition name -> :class:`EvaluationResult`, in the conditions' order."""
    noise_seed = int(seed if perturbation_seed is None else perturbation_seed)
    n_conditions, size = len(conditions), conditions.size
    returns = np.zeros((n_conditions, n_episodes), dtype=np.float64)
    lengths = np.zeros((n_conditions, n_episodes), dtype=np.int64)
    check_spaces(model, venv)
    label = f"evaluate {conditions.names[0]}" if n_conditions == 1 else "protocol"
    with (
        frozen_normalization(venv),
        slot_envs(venv) as slots,
        tqdm(total=n_episodes * n_conditions, disable=not progress_bar, desc=label) as bar,
    ):
        for first in range(0, n_episodes, size):
            count = min(size, n_episodes - first)
            conditions.seed_wave(noise_seed, first)
            sampling_seed = wave_seed(noise_seed, first)
            with seeded_sampling(conditions.device, sampling_seed, enabled=not deterministic):
                r, n = _run_wave(model, venv, conditions, seed + first, count, deterministic, slots)
            returns[:, first : first + count], lengths[:, first : first + count] = r, n
            bar.update(count * n_conditions)
    seeds = np.arange(seed, seed + n_episodes, dtype=np.int64)
    return {
        name: EvaluationResult(
            returns=returns[c].copy(),
            lengths=lengths[c].copy(),
            seeds=seeds,
            perturbation=condition_label(conditions.perturbations[c]),
            deterministic=deterministic,
        )
        for c, name in enumerate(conditions.names)
    }


def _run_wave(
    model: Any,
    venv: VecEnv,
    conditions: Conditions,
    first_seed: int,
    count: int,
    deterministic: bool,
    slots: list[SlotEnv] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """One wave: episodes ``first_seed .. first_seed + count - 1`` in the first ``count`` slots
    of every group. ``slots``: the sub-envs, paused as their episode ends (None: step them all)."""
    n_conditions, size = len(conditions), conditions.size
    seed_next_resets(
        venv, slots, [first_seed + j for _ in range(n_conditions) for j in range(size)]
    )
    obs = venv.reset()
    active = np.tile(np.arange(size) < count, n_conditions)
    if slots is not None:
        for k in np.flatnonzero(~active):  # spare slots of the last wave
            slots[k].paused = True
    returns = np.zeros(venv.num_envs, dtype=np.float64)
    lengths = np.zeros(venv.num_envs, dtype=np.int64)
    everyone = np.ones(venv.num_envs, dtype=bool)
    states = None
    episode_start = np.ones(venv.num_envs, dtype=bool)
    actions: np.ndarray | None = None
    while active.any():
        check_finite(_take(obs, active), f"an observation of the episodes seeded from {first_seed}")
        if states is None and actions is not None:
            # feed-forward policy: act for the running slots only; finished slots (whose
            # auto-reset episodes are ignored) repeat their last action, which is valid
            running, _ = model.predict(conditions.inputs(obs, active), deterministic=deterministic)
            actions = actions.copy()
            actions[active] = running
        else:  # first step (every slot needs an action), or a recurrent policy (all slots)
            actions, states = model.predict(
                conditions.inputs(obs, everyone),
                state=states,
                episode_start=episode_start,
                deterministic=deterministic,
            )
            actions = np.asarray(actions)
        obs, rewards, dones, _ = venv.step(actions)
        returns[active] += rewards[active]
        lengths[active] += 1
        if slots is not None:
            for k in np.flatnonzero(active & dones):
                slots[k].paused = True
        active &= ~dones
        episode_start = dones
    shape = (n_conditions, size)
    return returns.reshape(shape)[:, :count], lengths.reshape(shape)[:, :count]
