"""Vectorised roll-outs of an SB3 model under an observation disturbance.

``evaluate(model, env, perturbation)`` is SB3's ``evaluate_policy`` with three additions the
paper's protocol needs (Section 6, Appendix C):

* the policy's input is disturbed -- ``x~ = perturbation(x)`` -- in the space the policy sees,
  i.e. after every VecEnv wrapper, including VecNormalize (whose statistics are frozen and whose
  reward scaling is switched off for the evaluation, so returns are in the task's units);
* episode ``i`` is always reset with seed ``seed + i``, whichever env slot runs it, so every
  agent and every condition sees the same episodes (common random numbers);
* the disturbance's random stream is re-seeded per batch of episodes, so for a fixed ``seed`` and
  number of envs every agent sees the same noise at the same step of the same episode.

Episodes run in waves of ``n_envs``: all slots are reset together with consecutive seeds, and a
wave ends when its last episode does. The policy and any attack run only for the slots still in
their episode. A VecEnv cannot step a subset of its envs, so a finished slot is still stepped;
on a DummyVecEnv (the usual case) its sub-env is paused for the rest of the wave -- the step
returns the last observation without simulating -- so it costs nothing (the sub-envs are
restored when ``evaluate`` returns). ``n_envs=1`` is the one-episode-at-a-time loop.
"""

from __future__ import annotations

import contextlib
import types
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, unwrap_vec_normalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn
from tqdm.auto import tqdm

from lrpg.disturbances.base import Perturbation, check_nonnegative_int, check_positive_int

#: What ``evaluate`` accepts as an environment.
EnvLike = VecEnv | gym.Env | Callable[[], gym.Env | VecEnv]


@dataclass(frozen=True)
class EvaluationResult:
    """Per-episode outcome of :func:`evaluate`.

    :param returns: undiscounted return of episode ``i`` (float64, shape ``(n_episodes,)``).
    :param lengths: number of steps of episode ``i`` (int64).
    :param seeds: reset seed of episode ``i`` (``seed + i``).
    :param perturbation: ``repr`` of the disturbance, ``"clean"`` without one.
    :param deterministic: whether actions were the policy's mode.
    """

    returns: np.ndarray
    lengths: np.ndarray
    seeds: np.ndarray
    perturbation: str = "clean"
    deterministic: bool = True
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_episodes(self) -> int:
        """Number of episodes."""
        return int(self.returns.shape[0])

    @property
    def mean(self) -> float:
        """Mean return."""
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        """Standard deviation of the returns (``ddof=0``, as SB3's ``evaluate_policy``)."""
        return float(np.std(self.returns))

    @property
    def mean_length(self) -> float:
        """Mean episode length."""
        return float(np.mean(self.lengths))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary with the per-episode lists."""
        return {
            "perturbation": self.perturbation,
            "deterministic": self.deterministic,
            "n_episodes": self.n_episodes,
            "mean": self.mean,
            "std": self.std,
            "mean_length": self.mean_length,
            "returns": self.returns.tolist(),
            "lengths": self.lengths.tolist(),
            "seeds": self.seeds.tolist(),
            **self.info,
        }


def _as_vec_env(env: EnvLike, n_envs: int | None, n_episodes: int) -> tuple[VecEnv, bool]:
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
def _frozen_normalization(venv: VecEnv) -> Iterator[None]:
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


def _check_finite(obs: Any, what: str) -> None:
    """Refuse observations holding NaN or an infinity (``what`` says where they came from)."""
    values = obs.values() if isinstance(obs, dict) else (obs,)
    for value in values:
        array = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else value
        array = np.asarray(array)
        if np.issubdtype(array.dtype, np.floating) and not np.isfinite(array).all():
            kind = "NaN" if np.isnan(array).any() else "an infinite value"
            raise ValueError(f"{what} contains {kind}; evaluation refuses to act on it")


def _check_spaces(model: Any, venv: VecEnv) -> None:
    """Refuse an environment whose observations do not have the shape the model was built for
    (instead of a broadcast error from inside the policy)."""
    expected = getattr(getattr(model, "observation_space", None), "shape", None)
    given = getattr(venv.observation_space, "shape", None)
    if expected is not None and given is not None and tuple(expected) != tuple(given):
        raise ValueError(
            f"the environment's observations have shape {tuple(given)}, but the model was "
            f"built for {tuple(expected)}; evaluate it on the environment it was trained on"
        )


class _Pausable(gym.Wrapper):
    """While ``paused``, ``step`` returns the last observation without simulating.

    Installed around the sub-envs of a DummyVecEnv for the length of an evaluation, so that a
    slot whose episode is over does not pay for stepping the auto-reset episode it would ignore.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.paused = False
        self._last: Any = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.paused = False
        self._last, info = self.env.reset(**kwargs)
        return self._last, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.paused:
            return self._last, 0.0, False, False, {}
        self._last, reward, terminated, truncated, info = self.env.step(action)
        return self._last, reward, terminated, truncated, info


def _step_running(venv: DummyVecEnv) -> VecEnvStepReturn:
    """``DummyVecEnv.step_wait`` that skips the paused slots (installed by :func:`_pausable_slots`).

    A paused slot's step is what :class:`_Pausable` would return -- its observation buffer
    already holds the last observation, reward 0, not done, an info with
    ``TimeLimit.truncated=False`` -- without the per-slot Python call. The running slots are
    stepped exactly as SB3 does. The infos are copied one level deep instead of
    ``copy.deepcopy`` (each step's info dicts are fresh), which for 300 slots was ~7% of a
    protocol run (docs/performance.md).
    """
    for k, env in enumerate(venv.envs):
        if env.paused:
            venv.buf_rews[k], venv.buf_dones[k] = 0.0, False
            venv.buf_infos[k] = {"TimeLimit.truncated": False}
            continue
        obs, venv.buf_rews[k], terminated, truncated, venv.buf_infos[k] = env.step(venv.actions[k])
        venv.buf_dones[k] = terminated or truncated
        venv.buf_infos[k]["TimeLimit.truncated"] = truncated and not terminated
        if venv.buf_dones[k]:
            venv.buf_infos[k]["terminal_observation"] = obs
            obs, venv.reset_infos[k] = env.reset()
        venv._save_obs(k, obs)
    infos = [dict(info) for info in venv.buf_infos]
    return venv._obs_from_buf(), np.copy(venv.buf_rews), np.copy(venv.buf_dones), infos


@contextlib.contextmanager
def _pausable_slots(venv: VecEnv) -> Iterator[list[_Pausable] | None]:
    """Wrap the sub-envs of the DummyVecEnv under ``venv`` in :class:`_Pausable`; restore them.

    A plain DummyVecEnv (``step_wait`` not overridden) also gets :func:`_step_running` as its
    ``step_wait`` for the duration. Yields None (nothing to pause) for other VecEnvs, e.g.
    SubprocVecEnv.
    """
    inner = venv
    while hasattr(inner, "venv"):
        inner = inner.venv
    if not isinstance(inner, DummyVecEnv):
        yield None
        return
    originals = list(inner.envs)
    inner.envs = [_Pausable(env) for env in originals]
    patched = type(inner).step_wait is DummyVecEnv.step_wait and "step_wait" not in vars(inner)
    if patched:
        inner.step_wait = types.MethodType(_step_running, inner)  # type: ignore[method-assign]
    try:
        yield inner.envs
    finally:
        if patched:
            del inner.step_wait
        inner.envs = originals


def _wave_seed(seed: int, first_episode: int) -> int:
    """Seed of the disturbance stream of the wave starting at ``first_episode``."""
    return int(np.random.SeedSequence([seed, first_episode]).generate_state(1, np.uint64)[0] >> 1)


class _Disturber:
    """Applies a perturbation to a VecEnv observation batch in the policy's tensor space."""

    def __init__(self, model: Any, perturbation: Perturbation | None) -> None:
        if perturbation is not None and not isinstance(perturbation, Perturbation):
            raise ValueError(
                f"perturbation must be a lrpg Perturbation or None, got {type(perturbation).__name__}"
            )
        self.perturbation = perturbation
        self.policy = getattr(model, "policy", None)
        if perturbation is not None and perturbation.requires_policy and self.policy is None:
            raise ValueError(f"{perturbation!r} needs model.policy, which the model lacks")
        self.device = getattr(model, "device", torch.device("cpu"))
        self.generator = torch.Generator()

    def __call__(self, obs: Any, active: np.ndarray) -> Any:
        """The policy inputs of the ``active`` slots.

        Random kernels disturb the whole batch (so the noise a slot sees does not depend on
        which other slots are still running: common random numbers across agents); attacks
        only the active slots (they cost a forward-backward pass per sample and step).
        """
        if self.perturbation is None:
            return _take(obs, active)
        if isinstance(obs, dict):
            raise ValueError("perturbations need array observations, got a dict observation")
        policy = self.policy if self.perturbation.requires_policy else None
        x = torch.as_tensor(obs if policy is None else obs[active], device=self.device)
        y = self.perturbation.perturb(x, policy=policy, generator=self.generator)
        _check_finite(y, f"the observation disturbed by {self.perturbation!r}")
        y = y.cpu().numpy()
        return y if policy is not None else y[active]


def _take(obs: Any, mask: np.ndarray) -> Any:
    """Rows ``mask`` of an observation batch (array or dict of arrays)."""
    if mask.all():
        return obs
    if isinstance(obs, dict):
        return {key: value[mask] for key, value in obs.items()}
    return obs[mask]


def evaluate(
    model: Any,
    env: EnvLike,
    perturbation: Perturbation | None = None,
    n_episodes: int = 50,
    seed: int = 0,
    *,
    deterministic: bool = True,
    n_envs: int | None = None,
    perturbation_seed: int | None = None,
    progress_bar: bool = False,
) -> EvaluationResult:
    """Run ``n_episodes`` episodes of ``model`` with its input disturbed by ``perturbation``.

    :param model: an SB3 model (PPO, A2C, SAC and subclasses) or any object with SB3's
        ``predict(obs, state, episode_start, deterministic)``; attacks also need ``.policy``.
    :param env: a VecEnv (its VecNormalize, if any, is used frozen), a ``gym.Env``, or a
        factory returning either; factories are called ``n_envs`` times and the envs closed.
    :param perturbation: the disturbance (``None``: clean evaluation).
    :param n_episodes: number of episodes.
    :param seed: episode ``i`` is reset with seed ``seed + i``.
    :param deterministic: use the policy's mode (SB3's default for evaluation). With
        ``False`` the action sampling is seeded per wave too, without touching torch's global
        random state.
    :param n_envs: number of parallel envs when ``env`` is a factory (default
        ``min(n_episodes, 16)``).
    :param perturbation_seed: seed of the disturbance's stream (default ``seed``).
    :param progress_bar: show a tqdm bar over episodes.
    :raises ValueError: on bad arguments, an environment whose observations do not have the
        model's shape, and observations containing NaN or an infinity.
    """
    n_episodes = check_positive_int("n_episodes", n_episodes)
    seed = check_nonnegative_int("seed", seed)
    disturb = _Disturber(model, perturbation)
    noise_seed = int(seed if perturbation_seed is None else perturbation_seed)
    venv, created = _as_vec_env(env, n_envs, n_episodes)
    returns = np.zeros(n_episodes, dtype=np.float64)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    try:
        _check_spaces(model, venv)
        with (
            _frozen_normalization(venv),
            _pausable_slots(venv) as slots,
            tqdm(
                total=n_episodes,
                disable=not progress_bar,
                desc=f"evaluate {disturb_name(perturbation)}",
            ) as bar,
        ):
            for first in range(0, n_episodes, venv.num_envs):
                count = min(venv.num_envs, n_episodes - first)
                wave_seed = _wave_seed(noise_seed, first)
                disturb.generator.manual_seed(wave_seed)
                with _seeded_sampling(disturb.device, wave_seed, enabled=not deterministic):
                    r, n = _run_wave(
                        model, venv, disturb, seed + first, count, deterministic, slots
                    )
                returns[first : first + count], lengths[first : first + count] = r, n
                bar.update(count)
    finally:
        if created:
            venv.close()
    return EvaluationResult(
        returns=returns,
        lengths=lengths,
        seeds=np.arange(seed, seed + n_episodes, dtype=np.int64),
        perturbation=disturb_name(perturbation),
        deterministic=deterministic,
    )


def disturb_name(perturbation: Perturbation | None) -> str:
    """The label of a condition in results: the perturbation's repr, ``"clean"`` for None."""
    return "clean" if perturbation is None else repr(perturbation)


@contextlib.contextmanager
def _seeded_sampling(device: Any, seed: int, enabled: bool) -> Iterator[None]:
    """Seed torch's global stream for stochastic action sampling, restoring it afterwards."""
    if not enabled:
        yield
        return
    device = torch.device(device)
    devices = [device] if device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        yield


def _run_wave(
    model: Any,
    venv: VecEnv,
    disturb: _Disturber,
    first_seed: int,
    count: int,
    deterministic: bool,
    slots: list[_Pausable] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run episodes ``first_seed .. first_seed + count - 1`` in slots ``0 .. count - 1``.

    ``slots``: the pausable sub-envs, paused as their episode ends (None: step them all).
    """
    venv.seed(first_seed)
    obs = venv.reset()
    active = np.arange(venv.num_envs) < count
    if slots is not None:
        for k in np.flatnonzero(~active):  # spare slots of the last wave
            slots[k].paused = True
    returns = np.zeros(venv.num_envs, dtype=np.float64)
    lengths = np.zeros(venv.num_envs, dtype=np.int64)
    states = None
    episode_start = np.ones(venv.num_envs, dtype=bool)
    actions: np.ndarray | None = None
    while active.any():
        _check_finite(
            _take(obs, active), f"an observation of the episodes seeded from {first_seed}"
        )
        if states is None and actions is not None:
            # feed-forward policy: act for the running slots only; finished slots (whose
            # auto-reset episodes are ignored) repeat their last action, which is valid
            running, _ = model.predict(disturb(obs, active), deterministic=deterministic)
            actions = actions.copy()
            actions[active] = running
        else:  # first step (every slot needs an action), or a recurrent policy (all slots)
            actions, states = model.predict(
                disturb(obs, np.ones(venv.num_envs, dtype=bool)),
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
    return returns[:count], lengths[:count]
