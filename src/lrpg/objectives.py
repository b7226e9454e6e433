"""The robustness objectives of LRPG on a batch: K_T (eqs. 6-7) and K_D (Section 6).

Both take a batch of observations ``x`` (what the policy sees, i.e. after ``VecNormalize`` when it
is used), draw ``y ~ T~(. | x)`` from their kernel (any :class:`lrpg.disturbances.base.Perturbation`)
and return a :class:`RobustLoss` whose ``loss`` is a scalar to *minimise* with the policy's
optimiser, in the same backward pass as the RL loss (eq. 8).

``K_T`` (eq. 6) is ``1/2 sum_u (pi(x,u) - pi(y,u))^2``, averaged over the batch. Both
objectives take one option, ``gradient``, with one meaning: which side of the comparison of
``pi(x)`` and ``pi(y)`` carries the gradient; the other side is held constant. For K_T,
``gradient="clean"`` (default) is eq. 7's direction, through ``pi(x)`` with ``pi(y)`` constant,
the one Theorem 2 covers; ``gradient="disturbed"`` goes through ``pi(y)`` with ``pi(x)``
constant (the disturbed policy is pulled towards the clean one), the direction of the authors'
released code, which the experiments train with and which Theorem 2 does not cover
(``docs/algorithms.md``). For continuous actions there are no probabilities; we use half the
squared Euclidean distance between the *mean actions* (tanh-squashed for SAC and other squashed
policies), which is eq. 6 for the deterministic part of the policy and has the same fixed
points (state-independent means).

``K_D`` (Section 6, eq. 3) is ``1/2 D(x)^2`` with the noise disadvantage
``D(x) = V(x) - sum_u pi(y,u) Q(x,u)``. Following ``DESIGN.md`` we write ``V(x)`` as
``sum_u pi(x,u) Q(x,u)`` (so ``D = 0`` exactly when both policies have the same value under the
learnt critic) and hold ``Q`` constant: the critic is fitted to returns, never to robustness.
The gradient flows through ``pi(y)`` only by default (``gradient="disturbed"``): minimising D
through ``pi(x)`` would lower the clean policy's value towards the disturbed one, i.e. buy
robustness by forgetting the task, which the lexicographic priority forbids; through ``pi(y)``
it makes the actions taken on disturbed observations as valuable at ``x`` as the clean ones.
``"clean"`` and ``"both"`` are there for ablations.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import torch
from gymnasium import spaces

from lrpg.disturbances.base import Perturbation
from lrpg.policy_adapter import policy_output

#: The deprecated ``KT(target=...)`` words, as the side that carries the gradient.
_TARGET_TO_GRADIENT = {"paper": "clean", "clean": "disturbed"}


@dataclass
class RobustLoss:
    """A robust loss on one batch: the scalar to minimise, its value and diagnostics on demand.

    ``value`` and ``diagnostics`` are read from the tensors only when asked for: a training loop
    that calls the objective once per minibatch and logs ``loss.detach()`` itself (as
    :class:`lrpg.algorithms._lrpg.LexicographicMixin` does, once per ``train()``) pays for
    neither the host reads nor the diagnostic arithmetic.
    """

    loss: torch.Tensor
    """Scalar tensor (mean over the batch) carrying the gradient chosen by the objective."""
    diagnostic_tensors: Callable[[], dict[str, torch.Tensor]] | None = field(
        default=None, repr=False
    )
    """Computes the diagnostics as scalar tensors (called without gradient, at most once)."""
    _diagnostics: dict[str, float] | None = field(default=None, init=False, repr=False)

    @property
    def value(self) -> float:
        """The objective's value on the batch (``loss`` as a float)."""
        return self.loss.item()

    @property
    def diagnostics(self) -> dict[str, float]:
        """Extra numbers, e.g. K_T's ``mean_abs_diff`` (the mean total-variation distance)."""
        if self._diagnostics is None:
            if self.diagnostic_tensors is None:
                self._diagnostics = {}
            else:
                with torch.no_grad():
                    tensors = self.diagnostic_tensors()
                self._diagnostics = {key: t.item() for key, t in tensors.items()}
        return self._diagnostics


def disturb(
    kernel: Perturbation, obs: torch.Tensor, policy: Any, generator: torch.Generator | None
) -> torch.Tensor:
    """Draw ``y ~ kernel(. | obs)`` without gradient; the policy is passed only to attacks."""
    if not isinstance(obs, torch.Tensor):
        raise ValueError(
            f"obs must be a torch.Tensor (dict observations are not supported), got {type(obs).__name__}"
        )
    y = kernel(obs, policy=policy if kernel.requires_policy else None, generator=generator)
    return y.detach()


def _outputs(policy: Any, obs: torch.Tensor, grad: bool) -> torch.Tensor:
    """``policy_output(policy, obs)``, without building a graph when ``grad`` is False (cheaper)."""
    with torch.set_grad_enabled(grad):
        return policy_output(policy, obs)


def _check_clean(clean: torch.Tensor, obs: torch.Tensor, name: str) -> torch.Tensor:
    if clean.shape[0] != obs.shape[0]:
        raise ValueError(
            f"{name} has batch size {clean.shape[0]}, expected {obs.shape[0]} (that of obs)"
        )
    return clean


def _check_kernel(kernel: Any) -> Perturbation:
    if not isinstance(kernel, Perturbation):
        raise ValueError(
            f"kernel must be a lrpg Perturbation (e.g. UniformNoise(bound)), got {type(kernel).__name__}"
        )
    return kernel


class KT:
    """The policy-invariance objective K_T of eq. 6 with the pseudo-gradient of eq. 7.

    :param kernel: the design kernel T~ (e.g. ``UniformNoise(2.0)``).
    :param gradient: the side that carries the gradient: ``"clean"`` (eq. 7: through pi(x),
        pi(y) constant; default) or ``"disturbed"`` (the authors' code: through pi(y), pi(x)
        constant).
    :param target: deprecated name of the same choice with the opposite words
        (``target="paper"`` is ``gradient="clean"``, ``target="clean"`` is
        ``gradient="disturbed"``); kept so that existing code and saved models still load.

    >>> import torch as th
    >>> from lrpg.disturbances.base import Perturbation
    >>> class Shift(Perturbation):
    ...     def perturb(self, obs, policy=None, generator=None):
    ...         return obs + 1.0
    >>> objective = KT(Shift())
    >>> out_x, out_y = th.tensor([[1.0, 0.0]]), th.tensor([[0.5, 0.5]])
    >>> objective.distance(out_x, out_y)  # 1/2 * (0.25 + 0.25)
    tensor([0.2500])
    """

    def __init__(
        self,
        kernel: Perturbation,
        gradient: Literal["clean", "disturbed"] | None = None,
        *,
        target: Literal["paper", "clean"] | None = None,
    ) -> None:
        if target is not None:
            if target not in _TARGET_TO_GRADIENT:
                raise ValueError(f"target must be 'paper' or 'clean', got {target!r}")
            if gradient is not None and gradient != _TARGET_TO_GRADIENT[target]:
                raise ValueError(
                    f"KT got gradient={gradient!r} and target={target!r}, which disagree; "
                    "pass gradient only"
                )
            warnings.warn(
                f"KT(target={target!r}) is deprecated: it is KT(gradient="
                f"{_TARGET_TO_GRADIENT[target]!r}) (the side that carries the gradient)",
                FutureWarning,
                stacklevel=2,
            )
            gradient = _TARGET_TO_GRADIENT[target]
        gradient = "clean" if gradient is None else gradient
        if gradient not in ("clean", "disturbed"):
            raise ValueError(f"gradient must be 'clean' or 'disturbed', got {gradient!r}")
        self.kernel = _check_kernel(kernel)
        self.gradient = gradient

    def __setstate__(self, state: dict[str, Any]) -> None:
        # models saved before the rename pickled ``target``; translate it
        if "target" in state and "gradient" not in state:
            state = dict(state)
            state["gradient"] = _TARGET_TO_GRADIENT[state.pop("target")]
        self.__dict__.update(state)

    def __repr__(self) -> str:
        return f"KT(kernel={self.kernel!r}, gradient={self.gradient!r})"

    @property
    def grad_clean(self) -> bool:
        """Whether ``pi(x)`` needs its graph (the gradient goes through the clean side)."""
        return self.gradient == "clean"

    @property
    def grad_disturbed(self) -> bool:
        """Whether ``pi(y)`` needs its graph (the gradient goes through the disturbed side)."""
        return self.gradient == "disturbed"

    @staticmethod
    def distance(out_x: torch.Tensor, out_y: torch.Tensor) -> torch.Tensor:
        """Per-sample ``1/2 ||out_x - out_y||^2`` (eq. 6's inner sum), shape ``(batch,)``."""
        return 0.5 * (out_x - out_y).pow(2).sum(dim=-1)

    def loss_from_outputs(self, out_x: torch.Tensor, out_y: torch.Tensor) -> RobustLoss:
        """K_T from the outputs at ``x`` and ``y``, with the gradient path chosen by ``gradient``.

        This is the hook for policies whose outputs are computed elsewhere (e.g. SAC's actor).
        """
        if self.gradient == "clean":
            per_sample = self.distance(out_x, out_y.detach())
        else:
            per_sample = self.distance(out_x.detach(), out_y)
        return RobustLoss(
            loss=per_sample.mean(),
            diagnostic_tensors=lambda: {
                "mean_abs_diff": (out_x - out_y).abs().sum(dim=-1).mul(0.5).mean()
            },
        )

    def loss(
        self,
        policy: Any,
        obs: torch.Tensor,
        generator: torch.Generator | None = None,
        clean_output: torch.Tensor | None = None,
    ) -> RobustLoss:
        """K_T on a batch: ``mean_x 1/2 sum_u (pi(x,u) - pi(y,u))^2`` with ``y = kernel(x)``.

        Only the side that carries the gradient is evaluated with autograd (``pi(x)`` for
        ``gradient="clean"``, ``pi(y)`` for ``"disturbed"``); the other is a constant.

        :param policy: the SB3 policy (or SAC actor) whose outputs are compared.
        :param obs: observations ``x`` of shape ``(batch, *obs_shape)``.
        :param generator: torch generator for the kernel's noise (reproducibility).
        :param clean_output: ``policy_output(policy, obs)`` when the caller has it already (e.g. from
            the forward pass of its own loss, with its graph); saves one forward pass.
        """
        y = disturb(self.kernel, obs, policy, generator)
        if clean_output is None:
            out_x = _outputs(policy, obs, grad=self.grad_clean)
        else:
            out_x = _check_clean(clean_output, obs, "clean_output")
        out_y = _outputs(policy, y, grad=self.grad_disturbed)
        return self.loss_from_outputs(out_x, out_y)


class KD:
    """The noise-disadvantage objective K_D = 1/2 D^2 of Section 6 (needs a Q critic).

    ``D(x) = sum_u (pi(x,u) - pi(y,u)) Q(x,u)`` with Q held constant; see the module docstring
    for why the gradient flows through ``pi(y)`` by default. Discrete actions only.

    :param kernel: the design kernel T~.
    :param gradient: the side that carries the gradient, as for :class:`KT`: ``"disturbed"``
        (pi(y), default), ``"clean"`` (pi(x)) or ``"both"``.
    """

    def __init__(
        self, kernel: Perturbation, gradient: Literal["disturbed", "clean", "both"] = "disturbed"
    ) -> None:
        if gradient not in ("disturbed", "clean", "both"):
            raise ValueError(f"gradient must be 'disturbed', 'clean' or 'both', got {gradient!r}")
        self.kernel = _check_kernel(kernel)
        self.gradient = gradient

    def __repr__(self) -> str:
        return f"KD(kernel={self.kernel!r}, gradient={self.gradient!r})"

    @property
    def grad_clean(self) -> bool:
        """Whether ``pi(x)`` needs its graph (``gradient`` is ``"clean"`` or ``"both"``)."""
        return self.gradient != "disturbed"

    @property
    def grad_disturbed(self) -> bool:
        """Whether ``pi(y)`` needs its graph (``gradient`` is ``"disturbed"`` or ``"both"``)."""
        return self.gradient != "clean"

    @staticmethod
    def check_action_space(action_space: spaces.Space) -> None:
        """Raise ``ValueError`` unless the action space is ``Discrete`` (Q(x, .) is a vector)."""
        if not isinstance(action_space, spaces.Discrete):
            raise ValueError(
                f"KD needs a Discrete action space (Q(x, u) for every u), got {action_space}"
            )

    def disadvantage(
        self, probs_x: torch.Tensor, probs_y: torch.Tensor, q_values: torch.Tensor
    ) -> torch.Tensor:
        """Per-sample ``D = sum_u (pi(x,u) - pi(y,u)) Q(x,u)`` (eq. 3), gradient as configured."""
        if probs_x.shape != q_values.shape or probs_y.shape != q_values.shape:
            raise ValueError(
                f"probs_x {tuple(probs_x.shape)}, probs_y {tuple(probs_y.shape)} and q_values "
                f"{tuple(q_values.shape)} must have the same (batch, n_actions) shape"
            )
        if self.gradient == "disturbed":
            probs_x = probs_x.detach()
        elif self.gradient == "clean":
            probs_y = probs_y.detach()
        return ((probs_x - probs_y) * q_values.detach()).sum(dim=-1)

    def loss_from_outputs(
        self, probs_x: torch.Tensor, probs_y: torch.Tensor, q_values: torch.Tensor
    ) -> RobustLoss:
        """K_D from the action probabilities at ``x`` and ``y`` and ``Q(x, .)``."""
        d = self.disadvantage(probs_x, probs_y, q_values)
        return RobustLoss(
            loss=0.5 * d.pow(2).mean(),
            diagnostic_tensors=lambda: {"mean_abs_disadvantage": d.abs().mean()},
        )

    def loss(
        self,
        policy: Any,
        obs: torch.Tensor,
        q_values: torch.Tensor,
        generator: torch.Generator | None = None,
        clean_probs: torch.Tensor | None = None,
    ) -> RobustLoss:
        """K_D on a batch: ``mean_x 1/2 D(x)^2`` with ``y = kernel(x)``.

        :param policy: the SB3 actor-critic policy (discrete actions).
        :param obs: observations ``x``.
        :param q_values: ``Q(x, .)`` of shape ``(batch, n_actions)`` (detached here).
        :param generator: torch generator for the kernel's noise.
        :param clean_probs: ``pi(x, .)`` when the caller has it already (saves a forward pass).
        """
        y = disturb(self.kernel, obs, policy, generator)
        if clean_probs is None:
            probs_x = _outputs(policy, obs, grad=self.grad_clean)
        else:
            probs_x = _check_clean(clean_probs, obs, "clean_probs")
        probs_y = _outputs(policy, y, grad=self.grad_disturbed)
        return self.loss_from_outputs(probs_x, probs_y, q_values)
