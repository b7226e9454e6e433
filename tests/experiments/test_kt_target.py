"""The experiments train K_T with the gradient direction of the authors' released code."""

import pytest

from lrpg.experiments.methods import get_method
from lrpg.experiments.paper import NoiseSizes

NOISE = NoiseSizes(uniform_bound=2.0, gaussian_std=0.5)


@pytest.mark.parametrize("name", ["lr_ppo_ku", "lr_ppo_kg", "lr_a2c_ku", "lr_sac_kg"])
def test_kt_methods_default_to_the_authors_direction(name: str) -> None:
    spec = get_method(name)
    options = spec.default_options()
    assert options["kt_gradient"] == "disturbed"
    assert spec.algorithm_kwargs(options, NOISE)["robustness"].gradient == "disturbed"


def test_eq7_direction_can_be_chosen_and_bad_values_are_refused() -> None:
    spec = get_method("lr_ppo_ku")
    options = {**spec.default_options(), "kt_gradient": "clean"}
    spec.validate_options(options)
    assert spec.algorithm_kwargs(options, NOISE)["robustness"].gradient == "clean"
    with pytest.raises(ValueError, match="kt_gradient"):
        spec.validate_options({**options, "kt_gradient": "sideways"})


@pytest.mark.parametrize(("target", "gradient"), [("paper", "clean"), ("clean", "disturbed")])
def test_the_old_kt_target_option_is_translated(target: str, gradient: str) -> None:
    spec = get_method("lr_ppo_ku")
    options = {"lexicographic": {}, "kt_target": target}
    spec.validate_options(options)
    assert spec.algorithm_kwargs(options, NOISE)["robustness"].gradient == gradient
    with pytest.raises(ValueError, match="disagree"):
        other = "clean" if gradient == "disturbed" else "disturbed"
        spec.validate_options({**options, "kt_gradient": other})


def test_kd_has_no_kt_gradient() -> None:
    assert "kt_gradient" not in get_method("lr_a2c_kd").default_options()
