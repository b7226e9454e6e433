"""The VecEnv side of an evaluation: which slot runs which episode, seeded how, paused when.

Episodes run in waves: every slot of the VecEnv is reset with the seed of the episode it runs,
and a wave ends when its last episode does. A VecEnv cannot step a subset of its envs, so a
finished slot is still stepped; on a DummyVecEnv (the usual case) each sub-env is wrapped in
:class:`SlotEnv` for the length of the evaluation, which pauses it (the step returns the last
observation without simulating, so it costs nothing) and seeds its next reset. Both go through
public interfaces only (``DummyVecEnv.envs`` and a gymnasium wrapper); other VecEnvs (e.g.
``SubprocVecEnv``) are seeded with ``VecEnv.seed`` and step every slot.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, unwrap_vec_normalize

from lrpg.disturbances.base import check_positive_int

#: What ``evaluate`` accepts as an environment.
EnvLike = VecEnv | gym.Env | Callable[[], gym.Env | VecEnv]


def as_vec_env(env: EnvLike, n_envs: int | None, n_episodes: int) -> tuple[VecEnv, bool]:
    """Return ``(vec_env, created)``; ``created`` envs are closed by the caller."""
    if isinstance(env, VecEnv):
        if n_envs is not None and n_envs != env.num_envs:
            raise ValueError(f"n_envs={n_envs} but the VecEnv has {env.num_envs} envs")
        return env, False
    if isinstance(env, gym.Env):
        if n_envs not in (None, 1):
            raise ValueError(f"n_envs={n_envs} needs an env factory, got a single gym.Env")
        return DummyVecEnv([lambda: env]), False
    if not callable(env):
        raise ValueError(
            f"env must be a VecEnv, a gym.Env or a callable returning one, got {type(env).__name__}"
        )
    first = env()
    if isinstance(first, VecEnv):
        if n_envs is not None and n_envs != first.num_envs:
            raise ValueError(f"n_envs={n_envs} but the factory's VecEnv has {first.num_envs} envs")
        return first, True
    count = min(n_episodes, 16) if n_envs is None else check_positive_int("n_envs", n_envs)
    made = [first] + [env() for _ in range(count - 1)]
    return DummyVecEnv([(lambda e=e: e) for e in made]), True


@contextlib.contextmanager
def frozen_normalization(venv: VecEnv) -> Iterator[None]:
    """Freeze VecNormalize statistics and switch reward scaling off; restore afterwards."""
    normalizer = unwrap_vec_normalize(venv)
    if normalizer is None:
        yield
        return
    saved = (normalizer.training, normalizer.norm_reward)
    normalizer.training, normalizer.norm_reward = False, False
    try:
        yield
    finally:
        normalizer.training, normalizer.norm_reward = saved


def check_finite(obs: Any, what: str) -> None:
    """Refuse observations holding NaN or an infinity (``what`` says where they came from)."""
    values = obs.values() if isinstance(obs, dict) else (obs,)
    for value in values:
        array = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else value
        array = np.asarray(array)
        if np.issubdtype(array.dtype, np.floating) and not np.isfinite(array).all():
            kind = "NaN" if np.isnan(array).any() else "an infinite value"
            raise ValueError(f"{what} contains {kind}; evaluation refuses to act on it")


def check_spaces(model: Any, venv: VecEnv) -> None:
    """Refuse an environment whose observations do not have the shape the model was built for
    (instead of a broadcast error from inside the policy)."""
    expected = getattr(getattr(model, "observation_space", None), "shape", None)
    given = getattr(venv.observation_space, "shape", None)
    if expected is not None and given is not None and tuple(expected) != tuple(given):
        raise ValueError(
            f"the environment's observations have shape {tuple(given)}, but the model was "
            f"built for {tuple(expected)}; evaluate it on the environment it was trained on"
        )


class SlotEnv(gym.Wrapper):
    """One slot of an evaluation: pausable, and with a one-shot seed for its next reset.

    While ``paused``, ``step`` returns the last observation without simulating, so a slot whose
    episode is over does not pay for stepping the auto-reset episode it would ignore.
    ``next_seed`` is used by the next ``reset``, then cleared (the auto-resets inside a wave
    continue the env's own random stream, as without it). It takes precedence over a seed the
    VecEnv passes: a DummyVecEnv made with ``seed=s`` passes ``s + k`` to slot ``k`` at its first
    reset, which for the second and later conditions of a protocol is not their episode's seed.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.paused = False
        self.next_seed: int | None = None
        self._last: Any = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        if self.next_seed is not None:
            kwargs["seed"] = self.next_seed
        self.next_seed = None
        self.paused = False
        self._last, info = self.env.reset(**kwargs)
        return self._last, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.paused:
            return self._last, 0.0, False, False, {}
        self._last, reward, terminated, truncated, info = self.env.step(action)
        return self._last, reward, terminated, truncated, info


def _innermost(venv: VecEnv) -> VecEnv:
    inner = venv
    while hasattr(inner, "venv"):
        inner = inner.venv
    return inner


@contextlib.contextmanager
def slot_envs(venv: VecEnv) -> Iterator[list[SlotEnv] | None]:
    """Wrap the sub-envs of the DummyVecEnv under ``venv`` in :class:`SlotEnv`; restore them.

    Yields None for other VecEnvs (nothing can be paused or seeded per slot there).
    """
    inner = _innermost(venv)
    if not isinstance(inner, DummyVecEnv):
        yield None
        return
    originals = list(inner.envs)
    inner.envs = [SlotEnv(env) for env in originals]
    try:
        yield inner.envs
    finally:
        inner.envs = originals


def seed_next_resets(venv: VecEnv, slots: list[SlotEnv] | None, seeds: list[int]) -> None:
    """Seed slot ``k``'s next reset with ``seeds[k]``.

    With :class:`SlotEnv` slots any seeds can be given; otherwise only consecutive ones
    (``VecEnv.seed(s)`` seeds slot ``k`` with ``s + k``), which is what one condition needs.
    """
    if slots is not None:
        for slot, seed in zip(slots, seeds, strict=True):
            slot.next_seed = int(seed)
        return
    if any(b - a != 1 for a, b in zip(seeds, seeds[1:], strict=False)):
        raise ValueError(
            f"several conditions side by side need a DummyVecEnv (per-slot seeds), got "
            f"{type(_innermost(venv)).__name__}; evaluate one condition at a time instead"
        )
    venv.seed(int(seeds[0]))
