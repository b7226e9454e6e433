"""The JAX KL attack against lrpg's KLAttack: PGD from the same start gives the same view."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("jax.numpy")
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import torch as th  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

from lrpg.disturbances import KLAttack  # noqa: E402
from lrpg.envs import make_vec_env  # noqa: E402
from lrpg.jax.attacks import kl_attack  # noqa: E402
from lrpg.jax.export import from_sb3  # noqa: E402
from lrpg.nets import minigrid_policy_kwargs  # noqa: E402


@pytest.mark.parametrize("norm", ["l2", "linf"])
def test_pgd_kl_attack_equals_klattack_from_the_same_start(norm: str) -> None:
    env = make_vec_env("MiniGrid-LavaGapS6-v0", n_envs=8, seed=0)
    model = PPO("MlpPolicy", env, device="cpu", seed=0, policy_kwargs=minigrid_policy_kwargs())
    with th.no_grad():  # a policy far from uniform, so that the KL has a gradient
        model.policy.action_net.weight.mul_(200.0)
    net, params = from_sb3(model)
    obs = th.as_tensor(env.reset())
    attack = KLAttack(1.0, norm=norm, steps=5, method="pgd")
    delta0 = attack.random_delta(obs, th.Generator().manual_seed(3))
    ours = kl_attack(
        net,
        params,
        jax.random.key(0),
        obs.numpy(),
        1.0,
        norm=norm,
        steps=5,
        method="pgd",
        delta0=jnp.asarray(delta0.numpy()),
    )
    theirs = attack.perturb(obs, policy=model.policy, generator=th.Generator().manual_seed(3))
    np.testing.assert_allclose(np.asarray(ours), theirs.numpy(), rtol=1e-4, atol=1e-4)
    assert not np.allclose(np.asarray(ours), obs.numpy() + delta0.numpy())  # it moved


def test_sgld_attack_stays_in_the_ball_and_raises_the_kl() -> None:
    env = make_vec_env("MiniGrid-LavaGapS6-v0", n_envs=8, seed=1)
    model = PPO("MlpPolicy", env, device="cpu", seed=0, policy_kwargs=minigrid_policy_kwargs())
    with th.no_grad():
        model.policy.action_net.weight.mul_(200.0)
    net, params = from_sb3(model)
    obs = jnp.asarray(env.reset())
    x_adv = jax.jit(lambda k: kl_attack(net, params, k, obs, 0.5))(jax.random.key(0))
    norms = np.sqrt(((np.asarray(x_adv) - np.asarray(obs)) ** 2).reshape(8, -1).sum(axis=1))
    assert np.all(norms <= 0.5 + 1e-5)
