"""Environment factories for the paper's experiments (Section 6 and Appendix C; the ids are
listed in :mod:`lrpg.experiments.paper`).

MiniGrid environments return their 7x7x3 *symbolic* image (object, colour and state indices as
small integers). The paper adds noise directly to these integers, which is why its bounds are
large (uniform bound 2 on LavaGap). :class:`MiniGridSymbolicObs` therefore turns the image into a
float32, channel-first array of the same integers: SB3 does not treat it as a pixel image (no
division by 255), and noise can be added to it without rounding.

Continuous-control environments use SB3's :class:`~stable_baselines3.common.vec_env.VecNormalize`
(``normalize=True``); noise then lives in the normalised space the policy sees.

:class:`ScaledReward` multiplies the rewards an algorithm learns from by a constant (the
authors' code trains A2C on LavaCrossing with rewards times 10); the episode returns SB3's
``Monitor`` records below it stay in the task's units.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from lrpg._checks import POSITIVE, check_number

#: names that are not gymnasium ids: name -> (gymnasium id, keyword arguments)
ENV_ALIASES: dict[str, tuple[str, dict[str, Any]]] = {
    "LunarLanderContinuous": ("LunarLander-v3", {"continuous": True}),
    "LunarLanderContinuous-v3": ("LunarLander-v3", {"continuous": True}),
}


def is_minigrid(env_id: str) -> bool:
    """True for MiniGrid ids (their observations are symbolic images)."""
    return env_id.startswith("MiniGrid-") or env_id.startswith("BabyAI-")


class MiniGridSymbolicObs(gym.ObservationWrapper):
    """MiniGrid's symbolic image as a float32, channel-first array of the same integers.

    The wrapped environment's observation is a dict with key ``"image"`` (H, W, 3) uint8; the
    result is ``image.transpose(2, 0, 1).astype(float32)`` with an observation space bounded by
    ``[0, max_value]``, where ``max_value`` is the largest index MiniGrid uses (10, the agent).

    >>> import gymnasium as gym, minigrid  # noqa: F401
    >>> env = MiniGridSymbolicObs(gym.make("MiniGrid-LavaGapS6-v0"))
    >>> obs, _ = env.reset(seed=0)
    >>> obs.shape, obs.dtype.name, env.observation_space.shape
    ((3, 7, 7), 'float32', (3, 7, 7))
    """

    def __init__(self, env: gym.Env, max_value: float = 10.0) -> None:
        super().__init__(env)
        image_space = env.observation_space["image"]  # type: ignore[index]
        height, width, channels = image_space.shape
        self.observation_space = spaces.Box(
            low=0.0, high=float(max_value), shape=(channels, height, width), dtype=np.float32
        )

    def observation(self, observation: dict[str, Any]) -> np.ndarray:
        return np.ascontiguousarray(np.transpose(observation["image"], (2, 0, 1)), dtype=np.float32)


class ScaledReward(VecEnvWrapper):
    """The rewards of ``venv`` multiplied by ``scale`` (DeepRL's ``RescaleNormalizer(scale)``,
    which the authors' configuration applies to A2C's LavaCrossing rewards).

    Put it above the ``Monitor``-wrapped copies (as :func:`lrpg.experiments.train.make_train_env`
    does): the algorithm's returns, advantages and time-limit bootstraps are then in scaled
    units, while the recorded episode returns (learning curves, LRPG's K1 estimate from
    ``ep_info_buffer``) and every evaluation stay in the task's.
    """

    def __init__(self, venv: VecEnv, scale: float) -> None:
        self.scale = check_number("reward scale", scale, POSITIVE)
        super().__init__(venv)

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        return obs, rewards * np.float32(self.scale), dones, infos


def reward_scale_of(venv: VecEnv | None) -> float:
    """The factor the :class:`ScaledReward` wrappers in ``venv``'s chain multiply rewards by
    (1.0 when there are none, or no environment)."""
    scale = 1.0
    while isinstance(venv, VecEnvWrapper):
        if isinstance(venv, ScaledReward):
            scale *= venv.scale
        venv = venv.venv
    return scale


def resolve_env_id(env_id: str) -> tuple[str, dict[str, Any]]:
    """Map a name (a gymnasium id or an alias such as ``LunarLanderContinuous``) to
    ``(gymnasium id, keyword arguments)``; unknown ids raise ``ValueError``."""
    if env_id in ENV_ALIASES:
        gym_id, kwargs = ENV_ALIASES[env_id]
        return gym_id, dict(kwargs)
    if is_minigrid(env_id):
        import minigrid  # noqa: F401  (registers the MiniGrid ids)
    if env_id.startswith("lrpg/"):
        import lrpg.toy_envs  # noqa: F401  (registers lrpg/LavaCorridor-v0, lrpg/SignMatch-v0)
    if env_id not in gym.registry:
        raise ValueError(
            f"env_id={env_id!r} is not a registered gymnasium environment nor an lrpg alias "
            f"({', '.join(ENV_ALIASES)}); the paper's environments are listed in "
            "lrpg.experiments.paper.PAPER_ENV_IDS"
        )
    return env_id, {}


def make_env(env_id: str, **env_kwargs: Any) -> gym.Env:
    """One environment, with the observation wrapper the paper's policies expect."""
    gym_id, alias_kwargs = resolve_env_id(env_id)
    env = gym.make(gym_id, **{**alias_kwargs, **env_kwargs})
    if is_minigrid(env_id):
        env = MiniGridSymbolicObs(env)
    return env


def make_vec_env(
    env_id: str,
    n_envs: int = 1,
    seed: int | None = 0,
    normalize: bool | dict[str, Any] = False,
    monitor_dir: str | None = None,
    vec_env_cls: type[VecEnv] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    wrapper: Callable[[gym.Env], gym.Env] | None = None,
) -> VecEnv:
    """A vectorised environment for training or evaluation.

    :param env_id: gymnasium id or alias (see :data:`ENV_ALIASES`).
    :param n_envs: number of parallel copies (``DummyVecEnv`` by default: on two cores it beats
        ``SubprocVecEnv``).
    :param seed: seed of the first copy (copy ``i`` gets ``seed + i``); None leaves them unseeded.
    :param normalize: wrap in ``VecNormalize``; a dict is passed to it as keyword arguments.
    :param monitor_dir: where SB3's ``Monitor`` writes its CSV files (None: not written).
    :param env_kwargs: extra keyword arguments for ``gym.make``.
    :param wrapper: an extra wrapper applied to each copy after the lrpg ones.
    """
    if not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
    resolve_env_id(env_id)  # fail early, with a clear message, on an unknown id
    kwargs = dict(env_kwargs or {})

    def factory() -> gym.Env:
        env = make_env(env_id, **kwargs)
        return wrapper(env) if wrapper is not None else env

    venv = sb3_make_vec_env(
        factory,
        n_envs=n_envs,
        seed=seed,
        monitor_dir=monitor_dir,
        vec_env_cls=vec_env_cls or DummyVecEnv,
    )
    if normalize:
        normalize_kwargs = normalize if isinstance(normalize, dict) else {}
        venv = VecNormalize(venv, **normalize_kwargs)
    return venv
