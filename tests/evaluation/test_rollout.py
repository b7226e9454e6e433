"""evaluate(): agreement with SB3's evaluate_policy, seeding, VecNormalize, bad input."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from lrpg.disturbances import CustomNoise, KLAttack, UniformNoise
from lrpg.evaluation import EvaluationResult, evaluate


@pytest.fixture(scope="module")
def cartpole_ppo() -> PPO:
    """A PPO agent trained for 2048 steps (~1 s): its CartPole episodes last 20-200 steps."""
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=512, batch_size=128, seed=0, device="cpu")
    return model.learn(2048)


def make_cartpole() -> gym.Env:
    return gym.make("CartPole-v1")


def test_clean_evaluate_equals_sb3_evaluate_policy_on_the_same_episodes(cartpole_ppo) -> None:
    """SB3 run one episode at a time, each reset with seed + i, against ours with 1 and 3 envs
    (whichever slot runs episode i): per-episode returns and lengths are equal, exactly."""
    n, seed = 7, 100
    sb3_returns, sb3_lengths = [], []
    for i in range(n):
        venv = DummyVecEnv([make_cartpole])
        venv.seed(seed + i)
        r, length = evaluate_policy(
            cartpole_ppo, venv, n_eval_episodes=1, return_episode_rewards=True, warn=False
        )
        sb3_returns += r
        sb3_lengths += length
    assert len(set(sb3_lengths)) > 2  # the episodes differ, so the comparison means something
    for n_envs in (1, 3):
        ours = evaluate(cartpole_ppo, make_cartpole, n_episodes=n, seed=seed, n_envs=n_envs)
        np.testing.assert_array_equal(ours.returns, sb3_returns)
        np.testing.assert_array_equal(ours.lengths, sb3_lengths)
        np.testing.assert_array_equal(ours.seeds, np.arange(seed, seed + n))


class RecordingNoise(CustomNoise):
    """Uniform noise that records the clean batch and the noise it drew at every call."""

    def __init__(self, bound: float = 0.0) -> None:
        self.inputs: list[np.ndarray] = []
        self.noises: list[np.ndarray] = []
        inner = UniformNoise(bound) if bound > 0 else None

        def fn(x: torch.Tensor, g: torch.Generator | None) -> torch.Tensor:
            xi = (
                torch.zeros_like(x)
                if inner is None
                else inner.perturb(torch.zeros_like(x), generator=g)
            )
            self.inputs.append(x.numpy().copy())
            self.noises.append(xi.numpy().copy())
            return x + xi

        super().__init__(fn, name="recording")


class ConstantAction:
    """A duck-typed model: always the same action."""

    def __init__(self, action: int) -> None:
        self.action = action

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ):
        return np.full(len(obs), self.action), None


def test_common_random_numbers_same_noise_for_every_agent() -> None:
    """Two agents whose trajectories differ draw the same noise at step t of each wave."""
    records, results = [], []
    for action in (0, 1):
        recorder = RecordingNoise(0.5)
        results.append(
            evaluate(
                ConstantAction(action), make_cartpole, recorder, n_episodes=4, seed=3, n_envs=2
            )
        )
        records.append(recorder)

    def by_wave(recorder: RecordingNoise, result) -> list[list[np.ndarray]]:
        first_wave = int(result.lengths[:2].max())  # a wave lasts as long as its longest episode
        return [recorder.noises[:first_wave], recorder.noises[first_wave:]]

    a, b = (by_wave(r, res) for r, res in zip(records, results, strict=True))
    assert not np.array_equal(records[0].inputs[1], records[1].inputs[1])  # different paths
    for wave in range(2):
        for t in range(min(len(a[wave]), len(b[wave]))):
            np.testing.assert_array_equal(a[wave][t], b[wave][t])
    # and the first observation of episode i is that of reset(seed=3 + i)
    first = [make_cartpole().reset(seed=3 + i)[0] for i in range(2)]
    np.testing.assert_array_equal(records[0].inputs[0], np.stack(first))


def test_perturbed_evaluation_is_reproducible_and_noise_matters(cartpole_ppo) -> None:
    kernel = UniformNoise(0.5)
    one = evaluate(cartpole_ppo, make_cartpole, kernel, n_episodes=6, seed=0, n_envs=3)
    two = evaluate(cartpole_ppo, make_cartpole, kernel, n_episodes=6, seed=0, n_envs=3)
    other = evaluate(
        cartpole_ppo, make_cartpole, kernel, n_episodes=6, seed=0, n_envs=3, perturbation_seed=9
    )
    clean = evaluate(cartpole_ppo, make_cartpole, n_episodes=6, seed=0, n_envs=3)
    np.testing.assert_array_equal(one.returns, two.returns)
    assert not np.array_equal(one.returns, other.returns)
    assert not np.array_equal(one.returns, clean.returns)
    assert one.perturbation == "UniformNoise(bound=0.5)" and clean.perturbation == "clean"


def test_kl_attack_in_evaluation_hurts_more_than_noise_of_the_same_size(cartpole_ppo) -> None:
    """Measured: clean 69, uniform noise (bound 1) 54, KL attack (eps 1) 26."""
    kwargs = {"n_episodes": 12, "seed": 0, "n_envs": 12}
    clean = evaluate(cartpole_ppo, make_cartpole, **kwargs)
    noisy = evaluate(cartpole_ppo, make_cartpole, UniformNoise(1.0), **kwargs)
    attacked = evaluate(cartpole_ppo, make_cartpole, KLAttack(1.0), **kwargs)
    assert attacked.mean < 0.5 * clean.mean and attacked.mean < noisy.mean


def test_stochastic_actions_are_seeded_without_touching_global_rng(cartpole_ppo) -> None:
    state = torch.get_rng_state()
    one = evaluate(cartpole_ppo, make_cartpole, n_episodes=4, seed=0, deterministic=False)
    assert torch.equal(torch.get_rng_state(), state)
    two = evaluate(cartpole_ppo, make_cartpole, n_episodes=4, seed=0, deterministic=False)
    np.testing.assert_array_equal(one.returns, two.returns)
    assert not one.deterministic


def test_vec_normalize_obs_are_normalised_before_the_noise_and_stats_stay_frozen(
    cartpole_ppo,
) -> None:
    venv = VecNormalize(DummyVecEnv([make_cartpole] * 2), norm_obs=True, norm_reward=True)
    venv.reset()
    for _ in range(50):  # fill the running statistics
        venv.step(np.array([0, 1]))
    mean, var = venv.obs_rms.mean.copy(), venv.obs_rms.var.copy()
    recorder = RecordingNoise()
    result = evaluate(cartpole_ppo, venv, recorder, n_episodes=2, seed=4)
    raw_first = np.stack([make_cartpole().reset(seed=4 + i)[0] for i in range(2)])
    np.testing.assert_allclose(recorder.inputs[0], venv.normalize_obs(raw_first), rtol=1e-6)
    np.testing.assert_array_equal(venv.obs_rms.mean, mean)
    np.testing.assert_array_equal(venv.obs_rms.var, var)
    assert venv.training and venv.norm_reward  # restored
    # returns are in the task's units (CartPole pays 1 per step), not normalised rewards
    np.testing.assert_array_equal(result.returns, result.lengths.astype(float))


def test_result_helpers_and_to_dict() -> None:
    result = EvaluationResult(
        returns=np.array([1.0, 2.0, 6.0]), lengths=np.array([3, 4, 5]), seeds=np.array([0, 1, 2])
    )
    assert result.mean == 3.0 and result.mean_length == 4.0 and result.n_episodes == 3
    assert result.std == pytest.approx(np.sqrt(14 / 3))
    d = result.to_dict()
    assert d["returns"] == [1.0, 2.0, 6.0] and d["lengths"] == [3, 4, 5] and d["mean"] == 3.0


def test_accepts_a_gym_env_a_vec_env_factory_and_shows_progress(cartpole_ppo, capsys) -> None:
    from_env = evaluate(cartpole_ppo, make_cartpole(), n_episodes=2, seed=1)
    from_factory = evaluate(
        cartpole_ppo, lambda: DummyVecEnv([make_cartpole]), n_episodes=2, seed=1, progress_bar=True
    )
    np.testing.assert_array_equal(from_env.returns, from_factory.returns)
    assert "evaluate clean" in capsys.readouterr().err


class NaNAfter(gym.Wrapper):
    """Returns a NaN observation from the third step on."""

    def reset(self, **kwargs):
        self.t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, *rest = self.env.step(action)
        self.t += 1
        if self.t >= 3:
            obs = np.full_like(obs, np.nan)
        return (obs, *rest)


def test_nan_observations_raise(cartpole_ppo) -> None:
    with pytest.raises(ValueError, match="NaN"):
        evaluate(cartpole_ppo, lambda: NaNAfter(make_cartpole()), n_episodes=1)
    nan_noise = CustomNoise(lambda x, g: x * float("nan"), name="nan")
    with pytest.raises(ValueError, match="NaN"):
        evaluate(cartpole_ppo, make_cartpole, nan_noise, n_episodes=1)


def test_bad_arguments_raise(cartpole_ppo) -> None:
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate(cartpole_ppo, make_cartpole, n_episodes=0)
    with pytest.raises(ValueError, match="seed"):
        evaluate(cartpole_ppo, make_cartpole, seed=-1)
    with pytest.raises(ValueError, match="perturbation"):
        evaluate(cartpole_ppo, make_cartpole, perturbation=lambda x: x)
    with pytest.raises(ValueError, match="n_envs"):
        evaluate(cartpole_ppo, DummyVecEnv([make_cartpole]), n_envs=2)
    with pytest.raises(ValueError, match="policy"):
        evaluate(ConstantAction(0), make_cartpole, KLAttack(0.5), n_episodes=1)
    with pytest.raises(ValueError, match="env"):
        evaluate(cartpole_ppo, 3, n_episodes=1)


class StepCounter(gym.Wrapper):
    steps = 0

    def step(self, action):
        StepCounter.steps += 1
        return self.env.step(action)


def test_finished_slots_are_not_simulated_and_sub_envs_are_restored(cartpole_ppo) -> None:
    """On a DummyVecEnv, a slot whose episode is over is paused for the rest of its wave: the
    real envs take exactly sum(lengths) steps, and the VecEnv gets its own sub-envs back."""
    venv = DummyVecEnv([lambda: StepCounter(make_cartpole()) for _ in range(4)])
    originals = list(venv.envs)
    StepCounter.steps = 0
    result = evaluate(cartpole_ppo, venv, UniformNoise(0.1), n_episodes=6, seed=0)
    assert len(set(result.lengths.tolist())) > 1
    assert StepCounter.steps == result.lengths.sum()
    assert venv.envs == originals
    again = evaluate(
        cartpole_ppo, DummyVecEnv([make_cartpole] * 4), UniformNoise(0.1), n_episodes=6, seed=0
    )
    np.testing.assert_array_equal(result.returns, again.returns)


class InfAfter(NaNAfter):
    """Returns an infinite observation from the third step on."""

    def step(self, action):
        obs, *rest = self.env.step(action)
        self.t += 1
        if self.t >= 3:
            obs = np.full_like(obs, np.inf)
        return (obs, *rest)


def test_infinite_observations_and_wrong_shapes_are_refused_by_name(cartpole_ppo) -> None:
    from lrpg.evaluation import evaluate_protocol

    with pytest.raises(ValueError, match="observation .*contains an infinite value"):
        evaluate(cartpole_ppo, lambda: InfAfter(make_cartpole()), n_episodes=1)
    with pytest.raises(ValueError, match="contains an infinite value"):
        evaluate_protocol(
            cartpole_ppo,
            lambda n: DummyVecEnv([lambda: InfAfter(make_cartpole())] * n),
            {"clean": None},
            n_episodes=1,
        )
    wrong = lambda: gym.make("MountainCar-v0")  # noqa: E731 - 2 observations, not 4
    with pytest.raises(ValueError, match=r"observations have shape \(2,\).*built for \(4,\)"):
        evaluate(cartpole_ppo, wrong, n_episodes=1)
