"""The experiments train K_T with the gradient direction of the authors' released code."""

import pytest

from lrpg.experiments.methods import get_method


@pytest.mark.parametrize("name", ["lr_ppo_ku", "lr_ppo_kg", "lr_a2c_ku", "lr_sac_kg"])
def test_kt_methods_default_to_the_clean_target(name: str) -> None:
    spec = get_method(name)
    options = spec.default_options()
    assert options["kt_target"] == "clean"
    kwargs = spec.algorithm_kwargs(options, {"uniform_bound": 2.0, "gaussian_std": 0.5})
    assert kwargs["robustness"].target == "clean"


def test_paper_target_can_be_chosen_and_bad_targets_are_refused() -> None:
    spec = get_method("lr_ppo_ku")
    options = {**spec.default_options(), "kt_target": "paper"}
    spec.validate_options(options)
    kwargs = spec.algorithm_kwargs(options, {"uniform_bound": 2.0, "gaussian_std": 0.5})
    assert kwargs["robustness"].target == "paper"
    with pytest.raises(ValueError, match="kt_target"):
        spec.validate_options({**options, "kt_target": "sideways"})


def test_kd_has_no_kt_target() -> None:
    assert "kt_target" not in get_method("lr_a2c_kd").default_options()
