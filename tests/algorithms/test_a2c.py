"""Tests of LR-A2C and its Q-A2C critic for K_D: bit-for-bit regression against SB3's A2C,
warm-up, the Q head, save/load, and learning tests on the LavaCorridor probe environment."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C
from stable_baselines3.common.vec_env import VecNormalize

from lrpg.algorithms.a2c import LRA2C
from lrpg.disturbances import UniformNoise
from lrpg.evaluation import evaluate
from lrpg.objectives import KD, KT
from lrpg.toy_envs import LavaCorridor
from sb3_testing import RolloutSnapshots, assert_same_params, lava_env, states_equal

SMALL = dict(n_steps=8, seed=3, device="cpu")


@pytest.mark.parametrize("use_rms_prop", [True, False])
def test_bit_for_bit_with_a2c_without_robustness(use_rms_prop: bool) -> None:
    kw = dict(n_steps=5, seed=11, device="cpu", use_rms_prop=use_rms_prop, normalize_advantage=True)
    upstream = A2C("MlpPolicy", "CartPole-v1", **kw).learn(400)
    ours = LRA2C("MlpPolicy", "CartPole-v1", **kw).learn(400)
    assert_same_params(upstream, ours)


def test_warmup_is_bit_for_bit_then_the_robust_term_changes_the_update() -> None:
    # 10 updates at num_timesteps = 16, 32, ..., 160; warm-up 0.3: robust from the 4th update on.
    upstream_snaps, ours_snaps = RolloutSnapshots(), RolloutSnapshots()
    A2C("MlpPolicy", lava_env(), **SMALL).learn(160, callback=upstream_snaps)
    model = LRA2C(
        "MlpPolicy",
        lava_env(),
        robustness=KT(UniformNoise(0.5)),
        lexicographic={"warmup_fraction": 0.3},
        **SMALL,
    ).learn(160, callback=ours_snaps)
    equal = [
        states_equal(a, b) for a, b in zip(upstream_snaps.states, ours_snaps.states, strict=True)
    ]
    assert equal == [True] * 4 + [False] * 6
    assert model.lexicographic_state.n_updates == 7
    assert model.logger.name_to_value["train/robust_loss"] > 0.0


def test_kd_q_head_regression_save_load_and_predict(tmp_path) -> None:  # noqa: ANN001
    model = LRA2C(
        "MlpPolicy",
        lava_env(4),
        robustness=KD(UniformNoise(0.5)),
        lexicographic={"warmup_fraction": 0.5},
        learning_rate=3e-3,
        **SMALL,
    )
    assert model.policy.q_net.out_features == 3
    assert any(
        p is model.policy.q_net.weight
        for g in model.policy.optimizer.param_groups
        for p in g["params"]
    )
    model.learn(3000)
    logs = model.logger.name_to_value
    assert logs["train/q_loss"] >= 0.0 and logs["train/robust_loss"] >= 0.0
    obs = np.eye(9, dtype=np.float32)
    q = model.predict_q(obs)
    assert q.shape == (9, 3)
    model.save(tmp_path / "kd")
    loaded = LRA2C.load(tmp_path / "kd", device="cpu")
    assert th.equal(loaded.predict_q(obs), q)
    noisy = obs + np.random.default_rng(1).uniform(-0.5, 0.5, obs.shape).astype(np.float32)
    assert np.array_equal(
        model.predict(noisy, deterministic=True)[0], loaded.predict(noisy, deterministic=True)[0]
    )
    assert loaded.lexicographic_state.state_dict() == model.lexicographic_state.state_dict()
    assert isinstance(loaded.robustness, KD) and loaded.robustness.gradient == "disturbed"


def test_q_head_fits_returns() -> None:
    """The Q head regresses Q(x, u_t) on the returns: on the corridor's first cell, after training,
    Q(x0, right) (the only safe move) is close to the optimal return and above the lava moves."""
    th.set_num_threads(1)
    model = LRA2C(
        "MlpPolicy",
        lava_env(8),
        robustness=KD(UniformNoise(0.5)),
        lexicographic={"warmup_fraction": 1.0},
        learning_rate=3e-3,
        gamma=1.0,
        ent_coef=0.01,
        seed=0,
        n_steps=8,
        device="cpu",
    ).learn(15_000)
    q = model.predict_q(np.eye(9, dtype=np.float32)[:1])[0]
    assert q[LavaCorridor.RIGHT] == pytest.approx(1.0, abs=0.15)
    assert (
        q[LavaCorridor.RIGHT] > q[LavaCorridor.UP] + 0.5
        and q[LavaCorridor.RIGHT] > q[LavaCorridor.DOWN] + 0.5
    )


def test_predict_q_without_kd_and_vecnormalize() -> None:
    env = VecNormalize(lava_env(), norm_reward=True)
    model = LRA2C(
        "MlpPolicy",
        env,
        robustness=KT(UniformNoise(0.2)),
        lexicographic={"warmup_fraction": 0.0},
        **SMALL,
    )
    model.learn(64, progress_bar=True)
    with pytest.raises(ValueError, match="KD"):
        model.predict_q(np.zeros((1, 9), np.float32))
    with pytest.raises(ValueError, match="Discrete"):
        LRA2C("MlpPolicy", "Pendulum-v1", robustness=KD(UniformNoise(0.1)), **SMALL)


def noisy_return(model: A2C, bound: float = 0.5) -> tuple[float, float]:
    clean = evaluate(model, LavaCorridor(), n_episodes=1, seed=0).mean
    noisy = evaluate(
        model, lambda: LavaCorridor(), UniformNoise(bound), n_episodes=200, seed=0
    ).mean
    return clean, noisy


A2C_KW = dict(n_steps=8, learning_rate=3e-3, ent_coef=0.01, seed=0, device="cpu")
LEARNING_STEPS = 40_000


@pytest.fixture(scope="module")
def vanilla_returns() -> tuple[float, float]:
    """Clean and noisy returns of plain A2C on the corridor (shared by the two learning tests)."""
    th.set_num_threads(1)
    return noisy_return(A2C("MlpPolicy", lava_env(8), **A2C_KW).learn(LEARNING_STEPS))


def test_lr_a2c_kt_is_robust_on_lava_corridor(vanilla_returns: tuple[float, float]) -> None:
    """Learning test. Pass bar: LR-A2C(K_T)'s clean return is within the 1% tolerance of A2C's (both
    return 1) and its mean return under U[-0.5, 0.5] (200 episodes, common random numbers) is at
    least 0.12 higher. Measured (seeds 0 / 1, 40k steps): A2C 0.66 / 0.63, LR-A2C 0.88 / 0.86."""
    clean_v, noisy_v = vanilla_returns
    robust = LRA2C(
        "MlpPolicy", lava_env(8), robustness=KT(UniformNoise(0.5), gradient="disturbed"), **A2C_KW
    )
    clean_r, noisy_r = noisy_return(robust.learn(LEARNING_STEPS))
    assert clean_v == pytest.approx(1.0)
    assert clean_r >= 0.99 * clean_v
    assert noisy_r >= noisy_v + 0.12, (noisy_v, noisy_r)


def test_lr_a2c_kd_is_robust_on_lava_corridor(vanilla_returns: tuple[float, float]) -> None:
    """Learning test of LR-A2C(K_D) on the Q-A2C critic. Pass bar: clean return within 1% of A2C's
    and noisy return at least 0.1 higher. K_D's gradient carries a factor Q(x, .)^2 <= 1 on this
    corridor (returns in [0, 1]), so the test gives the robust term beta2 = 4 (paper: 1; with 1
    the gain is +0.02 to +0.05). Measured (seeds 0 / 1, 40k steps): A2C 0.66 / 0.63, LR-A2C(K_D)
    0.83 / 0.80."""
    clean_v, noisy_v = vanilla_returns
    robust = LRA2C(
        "MlpPolicy",
        lava_env(8),
        robustness=KD(UniformNoise(0.5)),
        lexicographic={"beta2": 4.0},
        **A2C_KW,
    )
    clean_r, noisy_r = noisy_return(robust.learn(LEARNING_STEPS))
    assert clean_r >= 0.99 * clean_v
    assert noisy_r >= noisy_v + 0.1, (noisy_v, noisy_r)
