"""The paper's tables reach the SB3 constructors with their exact values (Tables 3, 6 and the
continuous-control PPO/SAC tables of Appendix C)."""

from __future__ import annotations

import pytest
import torch

from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.train import build_model, make_train_env
from lrpg.nets import MiniGridCNN

LAVAGAP = "MiniGrid-LavaGapS6-v0"
CROSSING = "MiniGrid-LavaCrossingS9N1-v0"
DYNOBS = "MiniGrid-Dynamic-Obstacles-6x6-v0"


def _built(method: str, env_id: str):
    config = resolve_run_config(method, env_id, seed=0, preset="paper")
    env = make_train_env(config, None)
    model = build_model(config, env)
    return config, model


def _adam_eps(model) -> float:
    optimizer = (
        model.policy.optimizer if hasattr(model.policy, "optimizer") else model.actor.optimizer
    )
    assert isinstance(optimizer, torch.optim.Adam)
    return optimizer.param_groups[0]["eps"]


@pytest.mark.parametrize(
    ("env_id", "expected"),
    [
        # Table 6: Parallel Envs, Steps, gamma, alpha, Grad. Clip, Ratio Clip, Gae, Rollout, Epochs, E. Coeff
        (LAVAGAP, (8, 6_000_000, 0.95, 0.001, 1.0, 0.2, 0.95, 256, 10, 0.0)),
        (CROSSING, (8, 2_000_000, 0.99, 0.001, 1.0, 0.2, 0.95, 512, 10, 0.1)),
        (DYNOBS, (8, 800_000, 0.97, 0.001, 0.1, 0.2, 0.95, 256, 10, 0.01)),
    ],
)
def test_table6_ppo_minigrid(env_id, expected):
    config, model = _built("ppo", env_id)
    n_envs, steps, gamma, lr, grad_clip, ratio_clip, gae, rollout, epochs, ent = expected
    assert model.n_envs == n_envs
    assert config.hyperparams["n_timesteps"] == steps
    assert model.gamma == gamma
    assert model.learning_rate == lr
    assert model.max_grad_norm == grad_clip
    assert model.clip_range(1.0) == ratio_clip
    assert model.gae_lambda == gae
    assert model.n_steps == rollout
    assert model.n_epochs == epochs
    assert model.ent_coef == ent
    assert _adam_eps(model) == 1e-8  # epsilon(Adam)
    assert isinstance(model.policy.features_extractor, MiniGridCNN)
    assert model.policy.features_dim == 64
    # linear actor and critic heads on the 64 shared features (Appendix C.1)
    assert isinstance(model.policy.action_net, torch.nn.Linear)
    assert model.policy.action_net.in_features == 64
    assert model.policy.value_net.in_features == 64


@pytest.mark.parametrize(
    ("env_id", "expected"),
    [
        # Table 3: Parallel Envs, Steps, gamma, alpha, Grad. Clip, Gae, Rollout, E. Coeff, V. Coeff
        (LAVAGAP, (16, 2_000_000, 0.99, 0.00176, 0.9, 0.95, 64, 0.01, 0.05)),
        (CROSSING, (16, 2_000_000, 0.99, 0.00176, 0.9, 0.95, 64, 0.014, 0.05)),
        (DYNOBS, (16, 8_000_000, 0.98, 0.00181, 0.5, 0.95, 64, 0.011, 0.88)),
    ],
)
def test_table3_a2c_minigrid_with_adam(env_id, expected):
    config, model = _built("a2c", env_id)
    n_envs, steps, gamma, lr, grad_clip, gae, rollout, ent, vf = expected
    assert model.n_envs == n_envs
    assert config.hyperparams["n_timesteps"] == steps
    assert (model.gamma, model.learning_rate, model.max_grad_norm) == (gamma, lr, grad_clip)
    assert (model.gae_lambda, model.n_steps, model.ent_coef, model.vf_coef) == (
        gae,
        rollout,
        ent,
        vf,
    )
    assert _adam_eps(model) == 1e-8  # Adam, not SB3's default RMSprop


@pytest.mark.parametrize(
    ("env_id", "expected", "zoo"),
    [
        # Parallel Envs, Steps, gamma, alpha, Grad. Clip, Ratio Clip, Gae, Epochs, E. Coeff (the
        # paper's rows), then the zoo's: n_steps, batch_size, vf_coef, gSDE, log_std_init, and
        # whether rewards are normalised (the zoo's `normalize: true`)
        (
            "MountainCarContinuous-v0",
            (1, 20_000, 0.9999, 3e-4, 5.0, 0.2, 0.9, 10, 0.00429),
            (8, 256, 0.19, True, -3.29, True),
        ),
        (
            "LunarLanderContinuous",
            (16, 1_000_000, 0.999, 3e-4, 0.5, 0.2, 0.98, 4, 0.01),
            (1024, 64, 0.5, False, 0.0, False),
        ),
        (
            "BipedalWalker-v3",
            (32, 5_000_000, 0.999, 3e-4, 0.5, 0.18, 0.95, 10, 0.0),
            (2048, 64, 0.5, False, 0.0, True),
        ),
    ],
)
def test_ppo_continuous_table(env_id, expected, zoo):
    from stable_baselines3.common.vec_env import VecNormalize

    config, model = _built("ppo", env_id)
    n_envs, steps, gamma, lr, grad_clip, ratio_clip, gae, epochs, ent = expected
    assert model.n_envs == n_envs
    assert config.hyperparams["n_timesteps"] == steps
    assert (model.gamma, model.learning_rate, model.max_grad_norm) == (gamma, lr, grad_clip)
    assert (model.clip_range(1.0), model.gae_lambda, model.n_epochs, model.ent_coef) == (
        ratio_clip,
        gae,
        epochs,
        ent,
    )
    n_steps, batch_size, vf_coef, use_sde, log_std_init, norm_reward = zoo
    assert (model.n_steps, model.batch_size, model.vf_coef) == (n_steps, batch_size, vf_coef)
    assert model.use_sde is use_sde
    assert model.policy.log_std.detach().mean().item() == pytest.approx(log_std_init)
    normalizer = model.get_env()
    assert isinstance(normalizer, VecNormalize) and normalizer.norm_obs
    assert normalizer.norm_reward is norm_reward
    assert normalizer.gamma == (gamma if norm_reward else 0.99)  # the zoo's: the algorithm's
    layers = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    assert [layer.out_features for layer in layers] == [64, 64]
    assert model.policy.activation_fn is torch.nn.ReLU


@pytest.mark.parametrize(
    ("env_id", "expected", "zoo"),
    [
        # Steps, gamma, alpha, tau, Train Freq., Grad. Steps, MLP Arch (the paper's rows), then
        # the zoo's: buffer_size, batch_size, ent_coef, learning_starts, gSDE
        (
            "MountainCarContinuous-v0",
            (50_000, 0.9999, 3e-4, 0.01, 32, 32, [64, 64]),
            (50_000, 512, 0.1, 0, True),
        ),
        (
            "LunarLanderContinuous",
            (500_000, 0.99, 7.3e-4, 0.01, 1, 1, [400, 300]),
            (1_000_000, 256, "auto", 10_000, False),
        ),
        (
            "BipedalWalker-v3",
            (500_000, 0.98, 7.3e-4, 0.01, 64, 64, [400, 300]),
            (300_000, 256, "auto", 10_000, True),
        ),
    ],
)
def test_sac_continuous_table(env_id, expected, zoo):
    from stable_baselines3.common.vec_env import VecNormalize

    config, model = _built("sac", env_id)
    steps, gamma, lr, tau, train_freq, gradient_steps, arch = expected
    buffer_size, batch_size, ent_coef, learning_starts, use_sde = zoo
    assert (model.buffer_size, model.batch_size) == (buffer_size, batch_size)
    assert (model.ent_coef, model.learning_starts, model.use_sde) == (
        ent_coef,
        learning_starts,
        use_sde,
    )
    normalizer = model.get_env()
    assert isinstance(normalizer, VecNormalize) and normalizer.norm_obs
    assert not normalizer.norm_reward  # the zoo does not normalise SAC; the paper: observations
    assert config.hyperparams["n_timesteps"] == steps
    assert (model.gamma, model.lr_schedule(1.0), model.tau) == (gamma, lr, tau)
    # the zoo decays LunarLander's rate linearly to 0 (lin_7.3e-4); the others are constant
    halfway = lr / 2 if env_id == "LunarLanderContinuous" else lr
    assert model.lr_schedule(0.5) == pytest.approx(halfway)
    assert model.train_freq.frequency == train_freq
    assert model.gradient_steps == gradient_steps
    actor_layers = [m for m in model.actor.latent_pi if isinstance(m, torch.nn.Linear)]
    assert [layer.out_features for layer in actor_layers] == arch
    critic_layers = [m for m in model.critic.q_networks[0] if isinstance(m, torch.nn.Linear)]
    assert [layer.out_features for layer in critic_layers[:-1]] == arch


def test_overrides_reach_the_constructor():
    config = resolve_run_config(
        "ppo",
        LAVAGAP,
        3,
        "paper",
        ["n_steps=128", "n_envs=2", "policy_kwargs.optimizer_kwargs.eps=1.0e-5"],
    )
    model = build_model(config, make_train_env(config, None))
    assert (model.n_steps, model.n_envs, model.seed) == (128, 2, 3)
    assert _adam_eps(model) == 1e-5
    assert model.gamma == 0.95  # untouched keys keep the table's value


@pytest.mark.parametrize(
    ("method", "objective", "kernel", "size"),
    [
        ("lr_ppo_ku", "KT", "UniformNoise", ("bound", 2.0)),
        ("lr_ppo_kg", "KT", "GaussianNoise", ("std", 0.5)),
    ],
)
def test_lr_methods_get_the_papers_kernel(method, objective, kernel, size):
    pytest.importorskip("lrpg.algorithms.ppo")
    config, model = _built(method, LAVAGAP)
    assert type(model.robustness).__name__ == objective
    assert type(model.robustness.kernel).__name__ == kernel
    assert getattr(model.robustness.kernel, size[0]) == size[1]
    assert model.n_steps == 256 and model.gamma == 0.95  # the vanilla table still applies


def test_lr_a2c_kd_and_lr_sac():
    pytest.importorskip("lrpg.algorithms.a2c")
    config, model = _built("lr_a2c_kd", "MiniGrid-LavaCrossingS9N1-v0")
    assert type(model.robustness).__name__ == "KD"
    assert model.robustness.kernel.bound == 1.5  # LavaCrossing's bound (Appendix C)
    assert model.ent_coef == 0.014 and _adam_eps(model) == 1e-8
    config, model = _built("lr_sac_ku", "BipedalWalker-v3")
    assert model.robustness.kernel.bound == 0.05
    assert model.train_freq.frequency == 64


def test_sa_ppo_gets_kappa_and_attack_options():
    pytest.importorskip("lrpg.algorithms.sappo")
    config = resolve_run_config("sa_ppo_k0.1", LAVAGAP, 0, "quick")
    model = build_model(config, make_train_env(config, None))
    assert model.kappa == 0.1
    assert model.attack_steps == 2  # the quick preset's training attack
    assert model.n_epochs == 10 and model.ent_coef == 0.0


@pytest.mark.parametrize(
    ("env_id", "bound", "std"),
    [
        ("MountainCarContinuous-v0", 0.1, 0.05),
        ("LunarLanderContinuous", 0.1, 0.05),
        ("BipedalWalker-v3", 0.05, 0.025),
        (LAVAGAP, 2.0, 0.5),
    ],
)
def test_gaussian_kernel_is_half_the_bound_on_continuous_tasks(env_id, bound, std):
    """The authors' code's scale on the continuous tasks (docs/design-notes.md); MiniGrid keeps
    the paper's 0.5."""
    config, model = _built("lr_ppo_kg", env_id)
    assert config.noise.as_dict() == {"uniform_bound": bound, "gaussian_std": std}
    assert model.robustness.kernel.std == std
