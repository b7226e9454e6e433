"""All conditions of a protocol in one vectorised roll-out.

:func:`~lrpg.evaluation.evaluate` runs one condition at a time, and each wave costs as many
sequential policy calls as its longest episode. A protocol (Table 4: clean, T1, T2,
T_adv^{0.5, 1, 2}) therefore pays the long tail of every condition in turn. ``evaluate_protocol``
runs the conditions side by side -- the VecEnv's slots are split into one group per condition --
so the tails overlap, and attacks that differ only in their radius (``merge_key``) share one
batched call with a radius per sample (:meth:`KLAttack.perturb_radii`).

Every condition sees the same episodes as with ``evaluate`` (episode ``i`` reset with seed
``seed + i``), and the random kernels draw exactly the noise ``evaluate`` would draw with
``n_envs`` equal to the group size, so clean, noise and single-attack results are identical to
``evaluate``'s; merged attacks share one random stream, so their results differ from separate
runs (not in distribution).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv
from tqdm.auto import tqdm

from lrpg.disturbances.base import Perturbation, check_nonnegative_int, check_positive_int
from lrpg.evaluation.rollout import (
    EvaluationResult,
    _check_finite,
    _check_spaces,
    _frozen_normalization,
    _Pausable,
    _pausable_slots,
    _seeded_sampling,
    _wave_seed,
    disturb_name,
)


def _set_reset_seeds(venv: VecEnv, seeds: list[int]) -> None:
    """Seed slot ``k``'s next reset with ``seeds[k]`` (VecEnv.seed only gives ``s + k``)."""
    inner = venv
    while hasattr(inner, "venv"):
        inner = inner.venv
    inner.seed(0)  # validates and allocates; then overwrite with per-slot seeds
    inner._seeds = list(seeds)  # SB3 2.x: consumed by the next reset() (pinned <2.10)


class _Groups:
    """Slot layout and the perturbation plan of one protocol."""

    def __init__(self, model: Any, protocol: Mapping[str, Perturbation | None], size: int) -> None:
        self.names = list(protocol)
        self.perturbations = [protocol[name] for name in self.names]
        self.size = size
        self.policy = getattr(model, "policy", None)
        self.device = getattr(model, "device", torch.device("cpu"))
        self.generators = [torch.Generator() for _ in self.names]
        merged: dict[Any, list[int]] = {}
        self.alone: list[int] = []
        for c, p in enumerate(self.perturbations):
            if p is not None and not isinstance(p, Perturbation):
                raise ValueError(
                    f"protocol[{self.names[c]!r}] must be a Perturbation or None, got {type(p).__name__}"
                )
            if p is not None and p.requires_policy:
                if self.policy is None:
                    raise ValueError(f"{p!r} needs model.policy, which the model lacks")
                key = p.merge_key() if hasattr(p, "merge_key") else ("alone", c)
                merged.setdefault(key, []).append(c)
        self.attack_groups = list(merged.values())

    def slots(self, c: int) -> slice:
        return slice(c * self.size, (c + 1) * self.size)

    def seed_wave(self, noise_seed: int, first: int) -> None:
        for g in self.generators:
            g.manual_seed(_wave_seed(noise_seed, first))

    def inputs(self, obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The policy inputs of every slot (only the ``mask`` ones are computed for attacks)."""
        if isinstance(obs, dict):
            raise ValueError("evaluate_protocol needs array observations, got a dict observation")
        out = obs.astype(np.float32) if not np.issubdtype(obs.dtype, np.floating) else obs.copy()
        for c, p in enumerate(self.perturbations):
            if p is None or p.requires_policy:
                continue
            x = torch.as_tensor(obs[self.slots(c)], device=self.device)
            y = p.perturb(x, generator=self.generators[c])
            _check_finite(y, f"the observation disturbed by {p!r}")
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
            _check_finite(y, f"the observations disturbed by {first!r}")
            out[index] = y.cpu().numpy()
        return out


def evaluate_protocol(
    model: Any,
    env: VecEnv | Callable[[int], VecEnv],
    protocol: Mapping[str, Perturbation | None],
    n_episodes: int = 50,
    seed: int = 0,
    *,
    deterministic: bool = True,
    envs_per_condition: int | None = None,
    perturbation_seed: int | None = None,
    progress_bar: bool = False,
) -> dict[str, EvaluationResult]:
    """Evaluate ``model`` under every condition of ``protocol`` in one vectorised roll-out.

    :param model: a feed-forward SB3 model (or an object with SB3's ``predict``).
    :param env: a VecEnv whose ``num_envs`` is a multiple of ``len(protocol)`` (slot group ``c``
        runs condition ``c``), or a function ``n_envs -> VecEnv`` (e.g.
        ``lambda n: make_vec_env(env_id, n_envs=n)``), called with
        ``len(protocol) * envs_per_condition`` and closed afterwards.
    :param protocol: condition name -> perturbation (None: clean), e.g.
        :func:`lrpg.disturbances.evaluation_protocol`.
    :param envs_per_condition: group size when ``env`` is a function (default ``n_episodes``).
    :returns: condition name -> :class:`EvaluationResult`, in the protocol's order.

    Other arguments as :func:`~lrpg.evaluation.evaluate`.
    """
    n_episodes = check_positive_int("n_episodes", n_episodes)
    if not protocol:
        raise ValueError("protocol must name at least one condition, got an empty mapping")
    seed = check_nonnegative_int("seed", seed)
    n_conditions = len(protocol)
    created = not isinstance(env, VecEnv)
    if created:
        size = check_positive_int("envs_per_condition", envs_per_condition or n_episodes)
        venv = env(n_conditions * size)
    else:
        venv = env
        if venv.num_envs % n_conditions:
            raise ValueError(
                f"the VecEnv has {venv.num_envs} envs, not a multiple of the {n_conditions} conditions"
            )
        size = venv.num_envs // n_conditions
    groups = _Groups(model, protocol, size)
    noise_seed = int(seed if perturbation_seed is None else perturbation_seed)
    returns = np.zeros((n_conditions, n_episodes))
    lengths = np.zeros((n_conditions, n_episodes), dtype=np.int64)
    try:
        _check_spaces(model, venv)
        with (
            _frozen_normalization(venv),
            _pausable_slots(venv) as slots,
            tqdm(total=n_episodes * n_conditions, disable=not progress_bar, desc="protocol") as bar,
        ):
            for first in range(0, n_episodes, size):
                count = min(size, n_episodes - first)
                groups.seed_wave(noise_seed, first)
                wave_seed = _wave_seed(noise_seed, first)
                with _seeded_sampling(groups.device, wave_seed, enabled=not deterministic):
                    r, n = _run_protocol_wave(
                        model, venv, groups, seed + first, count, deterministic, slots
                    )
                returns[:, first : first + count], lengths[:, first : first + count] = r, n
                bar.update(count * n_conditions)
    finally:
        if created:
            venv.close()
    seeds = np.arange(seed, seed + n_episodes, dtype=np.int64)
    return {
        name: EvaluationResult(
            returns=returns[c].copy(),
            lengths=lengths[c].copy(),
            seeds=seeds,
            perturbation=disturb_name(groups.perturbations[c]),
            deterministic=deterministic,
        )
        for c, name in enumerate(groups.names)
    }


def _run_protocol_wave(
    model: Any,
    venv: VecEnv,
    groups: _Groups,
    first_seed: int,
    count: int,
    deterministic: bool,
    slots: list[_Pausable] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """One wave: episodes ``first_seed ..`` in the first ``count`` slots of every group."""
    n_conditions, size = len(groups.names), groups.size
    _set_reset_seeds(venv, [first_seed + j for _ in range(n_conditions) for j in range(size)])
    obs = venv.reset()
    active = np.tile(np.arange(size) < count, n_conditions)
    if slots is not None:
        for k in np.flatnonzero(~active):
            slots[k].paused = True
    returns = np.zeros(venv.num_envs)
    lengths = np.zeros(venv.num_envs, dtype=np.int64)
    actions: np.ndarray | None = None
    while active.any():
        _check_finite(obs[active], f"an observation of the episodes seeded from {first_seed}")
        if actions is None:  # first step: every slot needs an action
            everyone = np.ones(venv.num_envs, dtype=bool)
            actions, state = model.predict(
                groups.inputs(obs, everyone), deterministic=deterministic
            )
            if state is not None:
                raise ValueError("evaluate_protocol supports feed-forward policies; use evaluate")
            actions = np.asarray(actions)
        else:
            running, _ = model.predict(
                groups.inputs(obs, active)[active], deterministic=deterministic
            )
            actions = actions.copy()
            actions[active] = running
        obs, rewards, dones, _ = venv.step(actions)
        returns[active] += rewards[active]
        lengths[active] += 1
        if slots is not None:
            for k in np.flatnonzero(active & dones):
                slots[k].paused = True
        active &= ~dones
    shape = (n_conditions, size)
    return returns.reshape(shape)[:, :count], lengths.reshape(shape)[:, :count]
