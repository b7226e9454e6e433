"""LR-SAC: bit-for-bit SAC without robustness, the K_T term after the warm-up, PB-LRL bookkeeping,
save/load, VecNormalize and the progress bar."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from lrpg.algorithms.sac import LRSAC
from lrpg.disturbances import KLAttack, UniformNoise
from lrpg.disturbances.base import Perturbation
from lrpg.lexicographic import LexicographicConfig
from lrpg.objectives import KD, KT
from sb3_testing import assert_same_params, policy_state

SMALL = dict(
    learning_starts=50,
    batch_size=32,
    policy_kwargs=dict(net_arch=[32, 32]),
    seed=3,
    device="cpu",
)


class ActorTrace(BaseCallback):
    """Record a fingerprint of the actor's parameters after every environment step."""

    def __init__(self) -> None:
        super().__init__()
        self.trace: dict[int, th.Tensor] = {}

    def _on_step(self) -> bool:
        params = th.cat([p.detach().flatten() for p in self.model.actor.parameters()])
        self.trace[self.model.num_timesteps] = params.clone()
        return True


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "MountainCarContinuous-v0"])
def test_without_robustness_is_sac_bit_for_bit(env_id: str) -> None:
    upstream = SAC("MlpPolicy", env_id, **SMALL).learn(250)
    ours = LRSAC("MlpPolicy", env_id, robustness=None, **SMALL).learn(250)
    assert_same_params(upstream, ours)
    assert th.equal(upstream.log_ent_coef, ours.log_ent_coef)


def test_robust_term_changes_the_actor_only_after_the_warmup() -> None:
    total, warmup = 300, 0.5
    upstream_trace, ours_trace = ActorTrace(), ActorTrace()
    upstream = SAC("MlpPolicy", "Pendulum-v1", **SMALL).learn(total, callback=upstream_trace)
    ours = LRSAC(
        "MlpPolicy",
        "Pendulum-v1",
        robustness=KT(UniformNoise(0.5)),
        lexicographic=LexicographicConfig(warmup_fraction=warmup),
        **SMALL,
    ).learn(total, callback=ours_trace)
    # train() runs after the step that brings num_timesteps to t, so the parameters recorded at t
    # were produced by gradient steps taken at num_timesteps < t; the first robust update is the
    # one at num_timesteps = switch + 1 (the warm-up is num_timesteps <= warmup * total).
    switch = int(warmup * total)
    for t in range(1, switch + 2):
        assert th.equal(upstream_trace.trace[t], ours_trace.trace[t]), t
    assert not th.equal(upstream_trace.trace[switch + 2], ours_trace.trace[switch + 2])
    # the critic is fitted the same way, but it now sees a different actor: everything diverges
    assert not th.equal(
        policy_state(upstream)["actor.mu.weight"], policy_state(ours)["actor.mu.weight"]
    )


def test_robust_term_with_warmup_one_is_sac_bit_for_bit() -> None:
    upstream = SAC("MlpPolicy", "Pendulum-v1", **SMALL).learn(200)
    ours = LRSAC(
        "MlpPolicy",
        "Pendulum-v1",
        robustness=KT(UniformNoise(0.5)),
        lexicographic={"warmup_fraction": 1.0},
        **SMALL,
    ).learn(200)
    assert_same_params(upstream, ours)
    # the reference followed K1 during the warm-up (one Pendulum episode of 200 steps ended);
    # lambda never moved
    assert len(ours.lexicographic_state.history) == 1
    assert ours.lexicographic_state.n_updates == 0
    assert ours.lexicographic_state.lam == 0.0


def _k_t(model, kernel: Perturbation, n: int = 256) -> float:
    """K_T of the trained actor on replay observations, with a fixed noise draw."""
    obs = th.as_tensor(model.replay_buffer.observations[:n, 0])
    generator = th.Generator().manual_seed(0)
    with th.no_grad():
        return KT(kernel).loss(model.actor, obs, generator=generator).value


def test_robust_term_makes_the_mean_action_insensitive_to_the_noise() -> None:
    """The K_T gradient points the right way. With beta1 = 0 and eta = 0 (so lambda stays 0) the
    actor minimises K_T alone; pass bar: its K_T is below a quarter of SAC's after 300 steps
    (measured: 0.08 of it; the pseudo-gradient's noise floor keeps it from reaching 0)."""
    kernel = UniformNoise(1.0)
    config = LexicographicConfig(
        warmup_fraction=0.0, beta1=0.0, beta2=1.0, eta=0.0, weighting="paper"
    )
    kwargs = dict(SMALL, learning_rate=3e-3)
    upstream = SAC("MlpPolicy", "Pendulum-v1", **kwargs).learn(300)
    ours = LRSAC(
        "MlpPolicy", "Pendulum-v1", robustness=KT(kernel), lexicographic=config, **kwargs
    ).learn(300)
    assert ours.lexicographic_state.weights() == (0.0, 1.0)
    assert _k_t(ours, kernel) < 0.25 * _k_t(upstream, kernel)


def test_surrogate_k1_is_minus_the_actor_loss_once_per_gradient_step() -> None:
    model = LRSAC(
        "MlpPolicy",
        "Pendulum-v1",
        robustness=KT(UniformNoise(0.5)),
        lexicographic=LexicographicConfig.authors_code(warmup_fraction=0.0, window=1000),
        **SMALL,
    ).learn(120)
    state = model.lexicographic_state
    assert len(state.history) == model._n_updates == 120 - SMALL["learning_starts"]
    # every step but the first (no reference yet) moved lambda
    assert state.n_updates == model._n_updates - 1
    assert state.lam >= 0.0
    logged = model.logger.name_to_value
    assert logged["train/lambda"] == state.lam
    assert logged["train/k1"] == pytest.approx(state.history[-1])
    assert logged["train/actor_loss"] == pytest.approx(-state.history[-1])
    assert logged["train/robust_weight"] == pytest.approx(1.0 / (2.0 + state.lam), rel=1e-3)
    assert logged["train/robust_loss"] > 0.0


def test_return_k1_is_one_estimate_per_finished_episode() -> None:
    model = LRSAC(
        "MlpPolicy",
        "Pendulum-v1",
        robustness=KT(UniformNoise(0.5)),
        lexicographic=LexicographicConfig(warmup_fraction=0.0, k1_estimate="return"),
        **SMALL,
    )
    returns: list[float] = []

    class EpisodeEnd(BaseCallback):
        def _on_step(self) -> bool:
            if self.locals["dones"][0]:
                returns.append(float(self.locals["infos"][0]["episode"]["r"]))
            return True

    model.learn(450, callback=EpisodeEnd())  # Pendulum episodes last 200 steps: two end
    assert len(returns) == 2
    expected = [returns[0], (returns[0] + returns[1]) / 2]
    assert list(model.lexicographic_state.history) == pytest.approx(expected)
    assert model.lexicographic_state.n_updates == 1  # the second estimate moved lambda


def test_save_load_predict_and_lexicographic_state(tmp_path) -> None:
    model = LRSAC(
        "MlpPolicy",
        "Pendulum-v1",
        robustness=KT(UniformNoise(0.5), gradient="disturbed"),
        lexicographic=LexicographicConfig(warmup_fraction=0.0, eta=0.5, tolerance=0.3),
        **SMALL,
    ).learn(150)
    model.lexicographic_state.lam = 0.25  # make sure a non-default lambda round-trips
    path = tmp_path / "lrsac.zip"
    model.save(path)
    loaded = LRSAC.load(path, device="cpu")

    obs = np.random.default_rng(0).uniform(-1, 1, size=(16, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )
    assert_same_params(model, loaded)
    assert loaded.lexicographic_state.state_dict() == model.lexicographic_state.state_dict()
    assert loaded.lexicographic == model.lexicographic
    assert isinstance(loaded.robustness, KT)
    assert loaded.robustness.gradient == "disturbed" and loaded.robustness.kernel.bound == 0.5
    # the noise generator is not saved: it is rebuilt from the seed
    fresh = th.Generator().manual_seed(SMALL["seed"])
    assert th.equal(th.rand(5, generator=loaded._lrpg_generator), th.rand(5, generator=fresh))
    loaded.set_env(make_vec_env("Pendulum-v1", n_envs=1, seed=0))
    loaded.learn(60, reset_num_timesteps=False)  # training goes on after loading


class RecordingNoise(Perturbation):
    """Uniform noise that remembers the largest |obs| it was given."""

    def __init__(self) -> None:
        self.max_abs = 0.0
        self.calls = 0

    def perturb(self, obs, policy=None, generator=None):
        self.max_abs = max(self.max_abs, float(obs.abs().max()))
        self.calls += 1
        return obs + 0.1 * (2 * th.rand(obs.shape, generator=generator) - 1)


def test_vecnormalize_and_progress_bar() -> None:
    venv = VecNormalize(make_vec_env("MountainCarContinuous-v0", n_envs=2, seed=0), clip_obs=0.5)
    kernel = RecordingNoise()
    model = LRSAC(
        "MlpPolicy", venv, robustness=KT(kernel), lexicographic={"warmup_fraction": 0.0}, **SMALL
    )
    model.learn(140, progress_bar=True)
    assert kernel.calls == model._n_updates > 0
    # the kernel saw the normalised observations (clipped at 0.5), not MountainCar's raw ones
    assert 0.0 < kernel.max_abs <= 0.5


def test_rejects_kd_and_unknown_settings() -> None:
    with pytest.raises(ValueError, match="robustness"):
        LRSAC("MlpPolicy", "Pendulum-v1", robustness=KD(UniformNoise(0.5)), **SMALL)
    with pytest.raises(ValueError, match="lexicographic"):
        LRSAC("MlpPolicy", "Pendulum-v1", lexicographic={"beta": 2}, **SMALL)


@pytest.mark.parametrize("gradient", ["clean", "disturbed"])
def test_robust_loss_reusing_mu_x_matches_the_objective(gradient: str) -> None:
    """LR-SAC computes K_T from the mu(x) of SAC's own loss; value and gradient must be those of
    ``KT.loss`` on the actor (one forward pass on [x, y])."""
    model = LRSAC(
        "MlpPolicy", "Pendulum-v1", robustness=KT(UniformNoise(0.5), gradient=gradient), **SMALL
    )
    obs = th.as_tensor(np.random.default_rng(1).normal(size=(64, 3)).astype(np.float32))
    params = list(model.actor.parameters())

    mean_actions, _, _ = model.actor.get_action_dist_params(obs)
    model._lrpg_generator.manual_seed(7)
    fast = model._robust_loss(obs, mean_actions)
    fast_grads = th.autograd.grad(fast.loss, params, allow_unused=True)
    reference = model.robustness.loss(model.actor, obs, generator=th.Generator().manual_seed(7))
    reference_grads = th.autograd.grad(reference.loss, params, allow_unused=True)

    assert fast.value == pytest.approx(reference.value, rel=1e-6)
    assert fast.value > 0.0
    for a, b in zip(fast_grads, reference_grads, strict=True):
        if a is None or b is None:
            assert a is None and b is None
        else:
            th.testing.assert_close(a, b, rtol=1e-5, atol=1e-8)


def test_attack_as_design_kernel_receives_the_sac_policy() -> None:
    model = LRSAC(
        "MlpPolicy",
        "Pendulum-v1",
        robustness=KT(KLAttack(0.1, steps=2)),
        lexicographic={"warmup_fraction": 0.0},
        **dict(SMALL, learning_starts=20),
    ).learn(30)
    assert model.logger.name_to_value["train/robust_loss"] > 0.0


def test_same_seed_same_parameters_with_the_robust_term_on() -> None:
    """The kernel draws from the model's seeded generator: two runs agree bit for bit."""
    runs = [
        LRSAC(
            "MlpPolicy",
            "Pendulum-v1",
            robustness=KT(UniformNoise(0.5)),
            lexicographic={"warmup_fraction": 0.0},
            **SMALL,
        ).learn(120)
        for _ in range(2)
    ]
    assert_same_params(*runs)
