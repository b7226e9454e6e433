"""SA-PPO's warm-up without the attack: the same training, bit for bit.

During the warm-up SA-PPO's regulariser is multiplied away (``jnp.where(active, ...)``), yet its
SGLD attack (at radius ~0), which costs most of an update, used to run in every minibatch. The
drivers now compile the chunks that lie wholly inside the warm-up with ``skip_sa_attack=True``
(``x`` stands in for ``x_adv``). These tests pin that the skip changes nothing but the cost: the
warm-up test agrees with the program's own at every step count, and the agents, optimiser
states, keys and every metric of a training that skips are equal to the bit to one that does
not. (Dropping the joint ``[x, x_adv]`` pass instead, PPO's plain loss, was tried first: equal
to ~1e-5 relative, not to the bit, because the pass's shapes change the arithmetic.)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("jax.numpy")
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from lrpg.jax import lexicographic as jlex  # noqa: E402
from lrpg.jax import losses  # noqa: E402
from lrpg.jax.onpolicy import OnPolicy, TrainConfig, run_updates, train  # noqa: E402
from lrpg.lexicographic import LexicographicConfig  # noqa: E402

ENV_ID = "MiniGrid-LavaGapS6-v0"
PER_UPDATE = 4 * 32  # n_envs x n_steps below


def sappo(warmup_fraction: float, kappa: float = 1.0, updates: int = 6) -> TrainConfig:
    """SA-PPO on LavaGap, 4 envs x 32 steps per update, 2 epochs of 2 minibatches."""
    return TrainConfig(
        env_id=ENV_ID,
        n_envs=4,
        n_steps=32,
        batch_size=64,
        n_epochs=2,
        total_timesteps=updates * PER_UPDATE,
        loss=losses.LossConfig("ppo", ent_coef=0.01),
        sa=losses.SAConfig(kappa=kappa, attack_eps=1.0, attack_steps=3),
        lexicographic=LexicographicConfig(warmup_fraction=warmup_fraction),
    )


def assert_trees_equal(a: object, b: object) -> None:
    leaves_a, leaves_b = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(leaves_a) == len(leaves_b)
    for x, y in zip(leaves_a, leaves_b, strict=True):
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@settings(max_examples=40, deadline=None)
@given(
    fraction=st.floats(0.0, 1.0),
    total=st.integers(1, 10**7),
    count=st.integers(0, 10**7),
)
def test_the_warm_up_test_is_the_programs_own(fraction: float, total: int, count: int) -> None:
    trainer = OnPolicy(
        TrainConfig(
            total_timesteps=total,
            sa=losses.SAConfig(kappa=1.0, attack_eps=1.0),
            lexicographic=LexicographicConfig(warmup_fraction=fraction),
        )
    )
    in_program = jax.jit(lambda t: jlex.robust_active(trainer.config.lexicographic, t, total))
    assert trainer.sa_off_through(count) == (not bool(in_program(jnp.int32(count))))


def test_only_sappo_skips_and_kappa_zero_always_does() -> None:
    assert OnPolicy(sappo(0.5, kappa=0.0)).sa_off_through(10**6)
    plain = OnPolicy(TrainConfig(env_id=ENV_ID))
    assert not plain.sa_off_through(0)
    with pytest.raises(ValueError, match="SA-PPO only"):
        plain.update(None, skip_sa_attack=True)  # type: ignore[arg-type]


def test_training_across_the_warm_up_end_is_unchanged_by_the_chunking() -> None:
    """One chunk of 6 updates cannot skip (it straddles the warm-up's end); chunks of 2 skip in
    the first two (updates 1-4 end at or before 0.7 * 768 = 537.6 steps) and run the attack in
    the last. The final agents and all metrics are the same."""
    config = sappo(warmup_fraction=0.7)
    trainer = OnPolicy(config)
    assert [trainer.sa_off_through(k * PER_UPDATE) for k in (2, 4, 6)] == [True, True, False]
    one_state, one_metrics = train(config, seeds=[0, 1], chunk=6)
    split_state, split_metrics = train(config, seeds=[0, 1], chunk=2)
    assert_trees_equal(one_state, split_state)
    assert_trees_equal(one_metrics, split_metrics)
    assert np.all(np.asarray(one_metrics.loss.robust_loss)[4:] > 0)  # the attack after it


def test_the_skipping_program_leaves_the_attack_out() -> None:
    """The attack is an SGLD ``fori_loop`` (``while`` loops in the lowered program): the program
    of a warm-up chunk with the skip has fewer of them than the one without, so the skip does
    take the attack out (lowered, not compiled)."""
    trainer = OnPolicy(sappo(warmup_fraction=1.0))
    state = trainer.init_seeds([0])

    def whiles(skip: bool) -> int:
        lowered = jax.jit(lambda s: run_updates(trainer, s, 1, skip)).lower(state)
        return lowered.as_text().count("stablehlo.while")

    assert whiles(True) < whiles(False)


def test_the_warm_up_trains_the_same_agents_whatever_the_sa_loss() -> None:
    """In a warm-up chunk the SA term is multiplied away; it is computed with the KL's formula
    for ``sa_loss="authors"`` too, so that the warm-up (PPO) is one program and gives the same
    agents to the bit (the authors' formula there once changed the rounding of the shared pass,
    and the agents drifted apart within a few updates on Dynamic-Obstacles)."""
    runs = []
    for sa_loss in ("kl", "authors"):
        config = dataclasses.replace(
            sappo(warmup_fraction=1.0, updates=2),
            env_id="MiniGrid-Dynamic-Obstacles-6x6-v0",
            sa=losses.SAConfig(kappa=1.0, attack_eps=2.0, attack_steps=3, loss=sa_loss),
        )
        runs.append(train(config, seeds=[0], chunk=2))
    (state_kl, metrics_kl), (state_authors, metrics_authors) = runs
    assert_trees_equal(state_kl, state_authors)
    assert_trees_equal(metrics_kl, metrics_authors)
