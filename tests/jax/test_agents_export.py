"""A JAX agent exported to SB3: the saved .zip loads with SB3 and acts as the JAX agent does."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("jax.numpy")
import jax  # noqa: E402
import torch as th  # noqa: E402
from stable_baselines3 import A2C, PPO  # noqa: E402

from lrpg import KD, LRA2C, LexicographicConfig, UniformNoise  # noqa: E402
from lrpg.envs import make_vec_env  # noqa: E402
from lrpg.jax import lexicographic as jlex  # noqa: E402
from lrpg.jax.export import from_sb3, network_of, to_sb3  # noqa: E402
from lrpg.jax.networks import ActorCritic, categorical  # noqa: E402
from lrpg.nets import minigrid_policy_kwargs  # noqa: E402

ENV_ID = "MiniGrid-LavaGapS6-v0"


def _observations(n_envs: int = 8, n_steps: int = 6) -> np.ndarray:
    env = make_vec_env(ENV_ID, n_envs=n_envs, seed=3)
    rng = np.random.default_rng(3)
    seen = [env.reset()]
    for _ in range(n_steps):
        seen.append(env.step(rng.integers(0, 3, n_envs))[0])
    env.close()
    return np.concatenate(seen)


def _agent(q_head: bool = False) -> tuple[ActorCritic, dict]:
    """JAX parameters far from SB3's initial ones (non-uniform action probabilities)."""
    net = ActorCritic((3, 7, 7), 7, q_head=q_head)
    params = jax.jit(net.init)(jax.random.key(11))
    params["action"]["kernel"] = params["action"]["kernel"] * 300.0
    return net, params


def _sb3_probs(model, obs: np.ndarray) -> np.ndarray:  # noqa: ANN001
    with th.no_grad():
        return model.policy.get_distribution(th.as_tensor(obs)).distribution.probs.numpy()


@pytest.mark.parametrize("cls", [PPO, A2C])
def test_export_loads_with_sb3_and_gives_the_same_probabilities(cls, tmp_path) -> None:  # noqa: ANN001
    net, params = _agent()
    model = cls(
        "MlpPolicy",
        make_vec_env(ENV_ID, n_envs=2),
        device="cpu",
        seed=0,
        policy_kwargs=minigrid_policy_kwargs(),
    )
    assert network_of(model) == net
    to_sb3(net, params, model, path=tmp_path / "agent.zip")
    loaded = cls.load(tmp_path / "agent.zip", device="cpu")
    obs = _observations()
    logits, values = net.apply(params, obs)
    probs = np.asarray(categorical(logits)[1])
    assert probs.max() > 0.5  # not the near-uniform initial policy
    np.testing.assert_allclose(_sb3_probs(loaded, obs), probs, rtol=1e-5, atol=1e-6)
    with th.no_grad():
        sb3_values = loaded.policy.predict_values(th.as_tensor(obs)).numpy()[:, 0]
    np.testing.assert_allclose(sb3_values, np.asarray(values), rtol=1e-5, atol=1e-5)
    # and back: the loaded model's weights are the agent's exactly
    _, again = from_sb3(loaded)
    for name in params:
        for leaf in ("kernel", "bias"):
            np.testing.assert_array_equal(
                np.asarray(again[name][leaf]), np.asarray(params[name][leaf])
            )


def test_export_lra2c_kd_with_q_head_and_lexicographic_state(tmp_path) -> None:  # noqa: ANN001
    net, params = _agent(q_head=True)
    config = LexicographicConfig(window=3)
    model = LRA2C(
        "MlpPolicy",
        make_vec_env(ENV_ID, n_envs=2),
        device="cpu",
        seed=0,
        policy_kwargs=minigrid_policy_kwargs(),
        robustness=KD(UniformNoise(2.0)),
        lexicographic=config,
    )
    lex = jlex.init(config)
    for k1 in (0.5, 0.6, 0.4, 0.3):
        lex = jlex.step(config, lex, k1)
    to_sb3(net, params, model, path=tmp_path / "agent.zip", lexicographic=lex)
    loaded = LRA2C.load(tmp_path / "agent.zip", device="cpu")
    obs = _observations()
    probs = np.asarray(categorical(net.apply(params, obs)[0])[1])
    np.testing.assert_allclose(_sb3_probs(loaded, obs), probs, rtol=1e-5, atol=1e-6)
    with th.no_grad():
        q = loaded.policy.q_net(loaded.policy.extract_features(th.as_tensor(obs))).numpy()
    np.testing.assert_allclose(
        q, np.asarray(net.q_values(params, net.features(params, obs))), rtol=1e-5, atol=1e-5
    )
    state = loaded.lexicographic_state
    assert state.lam == pytest.approx(float(lex.lam), rel=1e-6) and state.lam > 0
    assert state.k1_hat == pytest.approx(float(lex.k1_hat), rel=1e-6)
    assert list(state.history) == pytest.approx([0.6, 0.4, 0.3], rel=1e-6)


def test_export_refuses_a_different_network() -> None:
    model = PPO(
        "MlpPolicy",
        make_vec_env(ENV_ID, n_envs=1),
        device="cpu",
        policy_kwargs=minigrid_policy_kwargs(),
    )
    net, params = _agent(q_head=True)
    with pytest.raises(ValueError, match="does not match"):
        to_sb3(net, params, model)
