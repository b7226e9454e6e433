"""Tests of LR-PPO: bit-for-bit regression against SB3's PPO, warm-up, save/load, SB3 features,
and the learning test on the LavaCorridor probe environment."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from lrpg.algorithms.ppo import LRPPO
from lrpg.disturbances import UniformNoise
from lrpg.evaluation import evaluate
from lrpg.lexicographic import LexicographicConfig
from lrpg.objectives import KD, KT
from lrpg.toy_envs import LavaCorridor
from sb3_testing import RolloutSnapshots, assert_same_params, lava_env, states_equal

SMALL = dict(n_steps=32, batch_size=32, n_epochs=2, seed=3, device="cpu")


def test_bit_for_bit_with_ppo_without_robustness() -> None:
    kw = dict(n_steps=64, batch_size=32, n_epochs=3, seed=5, device="cpu")
    upstream = PPO("MlpPolicy", "CartPole-v1", **kw).learn(512)
    ours = LRPPO("MlpPolicy", "CartPole-v1", **kw).learn(512)
    assert_same_params(upstream, ours)
    assert ours.robustness is None and ours.lexicographic_state.n_updates == 0


def test_warmup_is_bit_for_bit_then_the_robust_term_changes_the_update() -> None:
    # 10 updates at num_timesteps = 64, 128, ..., 640; warm-up 1/2: robust from the 6th update on.
    upstream_snaps, ours_snaps = RolloutSnapshots(), RolloutSnapshots()
    PPO("MlpPolicy", lava_env(), **SMALL).learn(640, callback=upstream_snaps)
    model = LRPPO(
        "MlpPolicy",
        lava_env(),
        robustness=KT(UniformNoise(0.5)),
        lexicographic={"warmup_fraction": 0.5},
        **SMALL,
    ).learn(640, callback=ours_snaps)
    equal = [
        states_equal(a, b) for a, b in zip(upstream_snaps.states, ours_snaps.states, strict=True)
    ]
    # snapshot i is taken after i updates (snapshot 0: initial parameters)
    assert equal == [True] * 6 + [False] * 4
    state = model.lexicographic_state
    # K1 is the recent return: one multiplier step per robust update (episodes end in each)
    assert state.n_updates == 5
    assert len(state.history) == 5  # the window filled during the warm-up too
    logs = model.logger.name_to_value
    assert logs["train/robust_weight"] == pytest.approx(1.0 / (2.0 + state.lam), rel=1e-3)
    assert logs["train/robust_loss"] > 0.0 and logs["train/lambda"] == state.lam >= 0.0
    assert {"train/k1", "train/k1_hat"} <= set(logs)


def test_paper_weighting_and_return_estimate() -> None:
    model = LRPPO(
        "MlpPolicy",
        lava_env(),
        robustness=KT(UniformNoise(0.5), gradient="disturbed"),
        lexicographic=LexicographicConfig(
            warmup_fraction=0.0, weighting="paper", k1_estimate="return", eta=0.5
        ),
        **SMALL,
    ).learn(640)
    logs = model.logger.name_to_value
    assert logs["train/robust_weight"] == 1.0  # beta2, unnormalised
    # one multiplier step per update once episodes have finished (every update here), not per minibatch
    assert model.lexicographic_state.n_updates == 10 - 1  # the first step only fills the window
    assert 0.0 <= logs["train/k1"] <= 1.0  # a mean return of LavaCorridor


def test_save_load_predict_same_actions(tmp_path) -> None:  # noqa: ANN001
    model = LRPPO(
        "MlpPolicy",
        lava_env(),
        robustness=KT(UniformNoise(0.5), gradient="disturbed"),
        lexicographic={"warmup_fraction": 0.0, "window": 7},
        **SMALL,
    ).learn(256)
    model.save(tmp_path / "lrppo")
    loaded = LRPPO.load(tmp_path / "lrppo", env=lava_env(), device="cpu")
    obs = np.eye(9, dtype=np.float32) + np.random.default_rng(0).uniform(-0.5, 0.5, (9, 9)).astype(
        np.float32
    )
    assert np.array_equal(
        model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )
    assert_same_params(model, loaded)
    assert loaded.lexicographic_state.state_dict() == model.lexicographic_state.state_dict()
    assert loaded.lexicographic.window == 7
    assert isinstance(loaded.robustness, KT) and loaded.robustness.gradient == "disturbed"
    assert loaded.robustness.kernel.bound == 0.5
    n = loaded.lexicographic_state.n_updates
    loaded.learn(64, reset_num_timesteps=False)  # training continues from the saved state
    assert loaded.lexicographic_state.n_updates == n + 1  # one step per rollout of 64 steps


def test_vecnormalize_callbacks_progress_bar_policy_kwargs(tmp_path) -> None:  # noqa: ANN001
    env = VecNormalize(make_vec_env("Pendulum-v1", n_envs=2, seed=0))
    model = LRPPO(
        "MlpPolicy",
        env,
        robustness=KT(UniformNoise(0.1)),
        lexicographic={"warmup_fraction": 0.0},
        policy_kwargs=dict(net_arch=[16], log_std_init=-1.0),
        **SMALL,
    )
    assert model.policy.mlp_extractor.latent_dim_pi == 16
    checkpoints = CheckpointCallback(save_freq=64, save_path=str(tmp_path), name_prefix="ck")
    model.learn(256, callback=checkpoints, progress_bar=True)
    assert len(list(tmp_path.glob("ck_*.zip"))) == 2
    logs = model.logger.name_to_value
    assert logs["train/robust_loss"] > 0.0  # 1/2 squared distance of the mean actions
    assert isinstance(model.action_space, spaces.Box)


def test_kd_gets_a_q_head_that_is_saved(tmp_path) -> None:  # noqa: ANN001
    model = LRPPO("MlpPolicy", lava_env(), robustness=KD(UniformNoise(0.5)), **SMALL).learn(192)
    assert model.policy.q_net.out_features == 3
    assert "train/q_loss" in model.logger.name_to_value
    model.save(tmp_path / "kd")
    loaded = LRPPO.load(tmp_path / "kd", device="cpu")
    assert_same_params(model, loaded)


def test_validation() -> None:
    with pytest.raises(ValueError, match="robustness must be"):
        LRPPO("MlpPolicy", lava_env(), robustness=UniformNoise(0.5), **SMALL)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="Discrete"):
        LRPPO("MlpPolicy", "Pendulum-v1", robustness=KD(UniformNoise(0.1)), **SMALL)
    with pytest.raises(ValueError, match="warmup_fraction"):
        LRPPO(
            "MlpPolicy",
            lava_env(),
            robustness=KT(UniformNoise(0.5)),
            lexicographic={"warmup_fraction": 2},
            **SMALL,
        )


def noisy_and_clean_returns(model: PPO, bound: float = 0.5) -> tuple[float, float]:
    clean = evaluate(
        model, LavaCorridor(), n_episodes=1, seed=0
    ).mean  # deterministic env and policy
    noisy = evaluate(
        model, lambda: LavaCorridor(), UniformNoise(bound), n_episodes=200, seed=0
    ).mean
    return clean, noisy


def test_lr_ppo_is_robust_on_lava_corridor() -> None:
    """Learning test. Pass bar: LR-PPO's clean return is within the 1% tolerance of vanilla PPO's
    (both solve the corridor: return 1) and its mean return under the training kernel U[-0.5, 0.5]
    (200 episodes, common random numbers) is at least 0.15 higher. Measured (seeds 0 / 1, 30k steps):
    vanilla 0.54 / 0.55, LR-PPO 0.97 / 0.97."""
    th.set_num_threads(1)
    kw = dict(
        n_steps=32,
        batch_size=64,
        n_epochs=4,
        learning_rate=3e-3,
        ent_coef=0.01,
        seed=0,
        device="cpu",
    )
    vanilla = PPO("MlpPolicy", lava_env(8), **kw).learn(30_000)
    robust = LRPPO(
        "MlpPolicy", lava_env(8), robustness=KT(UniformNoise(0.5), gradient="disturbed"), **kw
    ).learn(30_000)
    clean_v, noisy_v = noisy_and_clean_returns(vanilla)
    clean_r, noisy_r = noisy_and_clean_returns(robust)
    assert clean_v == pytest.approx(1.0)
    assert clean_r >= 0.99 * clean_v
    assert noisy_r >= noisy_v + 0.15, (noisy_v, noisy_r)


def test_surrogate_k1_steps_once_per_minibatch_after_the_warm_up() -> None:
    model = LRPPO(
        "MlpPolicy",
        lava_env(),
        robustness=KT(UniformNoise(0.5)),
        lexicographic=LexicographicConfig.authors_code(warmup_fraction=0.5),
        **SMALL,
    ).learn(640)
    state = model.lexicographic_state
    assert state.n_updates == 5 * 2 * 2  # 5 robust updates x 2 epochs x 2 minibatches
    assert len(state.history) == 25  # the window filled during the warm-up too


def test_evaluation_carries_pi_x_from_the_minibatch_pass_and_pi_y() -> None:
    from stable_baselines3.common.type_aliases import RolloutBufferSamples

    model = LRPPO(
        "MlpPolicy",
        lava_env(),
        robustness=KT(UniformNoise(0.5)),
        lexicographic={"warmup_fraction": 0.0},
        **SMALL,
    )
    model.joint_pass_max_batch = 0  # the two-pass path
    model._total_timesteps, model.num_timesteps = 10, 5  # past the (empty) warm-up
    obs = th.eye(9)[:5]
    zeros = th.zeros(5)
    batch = RolloutBufferSamples(obs, zeros, zeros, zeros, zeros, zeros)
    evaluation = model.lrpg_evaluate(batch, th.zeros(5, dtype=th.long))
    assert evaluation.out_x is not None and evaluation.out_x.requires_grad  # eq. 7: through pi(x)
    assert th.allclose(evaluation.out_x, model.policy.get_distribution(obs).distribution.probs)
    assert evaluation.out_y is not None and not evaluation.out_y.requires_grad
    assert not th.allclose(evaluation.out_y, evaluation.out_x)  # pi at the disturbed obs


def test_attack_as_design_kernel_receives_the_policy() -> None:
    from lrpg.disturbances import KLAttack

    seen: list[object] = []

    class SpyAttack(KLAttack):
        def perturb(self, obs, policy=None, generator=None):  # type: ignore[no-untyped-def]
            seen.append(policy)
            return super().perturb(obs, policy=policy, generator=generator)

    model = LRPPO(
        "MlpPolicy",
        lava_env(),
        robustness=KT(SpyAttack(0.5), gradient="disturbed"),
        lexicographic={"warmup_fraction": 0.0},
        **SMALL,
    ).learn(128)
    assert seen and all(p is model.policy for p in seen)
    assert model.logger.name_to_value["train/robust_loss"] >= 0.0


def test_non_finite_observations_stop_training_with_a_message_naming_them() -> None:
    import gymnasium as gym

    class InfAfterThree(gym.Wrapper):
        def reset(self, **kwargs):  # type: ignore[no-untyped-def]
            self.t = 0
            return self.env.reset(**kwargs)

        def step(self, action):  # type: ignore[no-untyped-def]
            obs, *rest = self.env.step(action)
            self.t += 1
            return (np.full_like(obs, np.inf) if self.t >= 3 else obs, *rest)

    env = make_vec_env(lambda: InfAfterThree(LavaCorridor()), n_envs=1, seed=0)
    model = LRPPO("MlpPolicy", env, robustness=KT(UniformNoise(0.5)), **SMALL)
    with pytest.raises(ValueError, match="inf.*observation"):
        model.learn(64)
