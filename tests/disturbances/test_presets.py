"""The paper's presets (Appendix C)."""

from __future__ import annotations

import pytest

from lrpg.disturbances import (
    GaussianNoise,
    KLAttack,
    UniformNoise,
    design_kernel,
    evaluation_protocol,
)


@pytest.mark.parametrize(
    "env_id, bound, std",
    [
        ("MiniGrid-LavaGapS6-v0", 2.0, 0.5),
        ("MiniGrid-Dynamic-Obstacles-6x6-v0", 2.0, 0.5),
        ("MiniGrid-LavaCrossingS9N1-v0", 1.5, 0.5),
        # continuous tasks: the Gaussian std is half the bound (the authors' code's scale)
        ("MountainCarContinuous-v0", 0.1, 0.05),
        ("LunarLanderContinuous", 0.1, 0.05),
        ("BipedalWalker-v3", 0.05, 0.025),
    ],
)
def test_uniform_bounds_per_environment(env_id: str, bound: float, std: float) -> None:
    kernel = design_kernel(env_id, "uniform")
    assert isinstance(kernel, UniformNoise) and kernel.bound == bound
    gaussian = design_kernel(env_id, "gaussian")
    assert isinstance(gaussian, GaussianNoise) and gaussian.std == std


def test_minigrid_protocol_has_the_adversarial_rows_of_table_4() -> None:
    protocol = evaluation_protocol("MiniGrid-LavaGapS6-v0")
    assert list(protocol) == ["clean", "T1", "T2", "T_adv_0.5", "T_adv_1", "T_adv_2"]
    assert protocol["clean"] is None
    attacks = [protocol[k] for k in ("T_adv_0.5", "T_adv_1", "T_adv_2")]
    assert all(isinstance(a, KLAttack) and a.norm == "l2" and a.method == "sgld" for a in attacks)
    assert [a.eps for a in attacks] == [0.5, 1.0, 2.0]


def test_continuous_protocol_has_no_attacks_unless_asked() -> None:
    assert list(evaluation_protocol("BipedalWalker-v3")) == ["clean", "T1", "T2"]
    protocol = evaluation_protocol(
        "BipedalWalker-v3", adversarial=True, attack_kwargs={"norm": "linf"}
    )
    assert protocol["T_adv_1"].norm == "linf"


def test_unknown_environment_or_kind_raises() -> None:
    with pytest.raises(ValueError, match="CartPole"):
        evaluation_protocol("CartPole-v1")
    with pytest.raises(ValueError, match="kind"):
        design_kernel("MiniGrid-LavaGapS6-v0", "laplace")


def test_the_facts_live_in_experiments_paper() -> None:
    import lrpg.disturbances as disturbances
    from lrpg.experiments import paper

    assert disturbances.evaluation_protocol is paper.evaluation_protocol
    assert disturbances.design_kernel is paper.design_kernel
    assert disturbances.PAPER_UNIFORM_BOUNDS is paper.PAPER_UNIFORM_BOUNDS
    # one function turns a condition name into a disturbance
    noise = paper.paper_noise("MiniGrid-LavaCrossingS9N1-v0")
    assert paper.perturbation("clean", noise) is None
    assert paper.perturbation("T1", noise).bound == 1.5
    assert paper.perturbation("T2", noise).std == 0.5
    attack = paper.perturbation("T_adv_1", noise, {"norm": "linf", "steps": 3})
    assert attack.eps == 1.0 and attack.norm == "linf"
    assert paper.paper_conditions("BipedalWalker-v3") == ["clean", "T1", "T2"]
