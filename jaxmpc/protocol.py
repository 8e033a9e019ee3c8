"""What the drivers need from a controller, written down: the receding-horizon protocol.

The batched closed loop ([`jaxmpc.closed_loop.closed_loop`][jaxmpc.closed_loop.closed_loop]), the step-by-step
[`LiveController`][jaxmpc.live.LiveController] and the receding-horizon step
([`jaxmpc.receding_horizon.receding_horizon_step`][jaxmpc.receding_horizon.receding_horizon_step]) use a controller through
[`RecedingHorizon`][jaxmpc.protocol.RecedingHorizon] only, and hand every controller the same [`Observation`][jaxmpc.protocol.Observation]:
the last ``N`` measurements and inputs, and the plant state where the driver knows it (the
simulated closed loop does; a model-based controller reads it, the others ignore it).

The library's JAX controllers implement it once, in
[`PlannedController`][jaxmpc.planner.PlannedController]; [`check_controller`][jaxmpc.protocol.check_controller] is the conformance
check every method passes in the tests (as scikit-learn's ``check_estimator``).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

from jaxmpc._lazy import jax
import numpy as np


class Observation(NamedTuple):
    """What a controller sees at decision sample ``k``: ``y_past: (N, n_y)`` the last ``N``
    measurements (``y[k]`` included), ``u_past: (N, n_u)`` the last ``N`` applied inputs
    (``u[k-N..k-1]``) and ``x: (n_x,)`` the plant state (``None`` where it is not known)."""

    y_past: jax.Array
    u_past: jax.Array
    x: jax.Array | None = None


@runtime_checkable
class RecedingHorizon(Protocol):
    """A receding-horizon controller: what the closed loop, the live controller and the
    receding-horizon step use.

    Attributes:
        horizon: ``N``, the length of the observation's windows and of the plan.
        n_y: outputs.
        n_u: inputs.
        u_lo: ``(n_u,)`` the input box's lower bounds.
        u_hi: ``(n_u,)`` the input box's upper bounds.
        n_knots: knots of the plan ``p: (n_knots, n_u)``; ``n_phases``: phases of an
            aligned profile (1 otherwise).
        n_features: width of `jaxmpc.planner.Decision.features` (what the drift guard
            compares).
    """

    horizon: int
    n_y: int
    n_u: int
    u_lo: np.ndarray
    u_hi: np.ndarray
    n_knots: int
    n_phases: int
    n_features: int

    def check_params(self, params: Any) -> None:
        """``ValueError`` unless ``params`` fit this controller (at the Python edge)."""

    def initial_guess(self) -> jax.Array:
        """The plan before the first decision, ``(n_knots, n_u)``."""

    def decide_on(self, params, observation: Observation, warm_p, key, radius=1.0, phase=0):
        """One decision (a [`Decision`][jaxmpc.planner.Decision]), pure and jit-able."""

    def warm_start(self, p, phase=0) -> jax.Array:
        """The plan ``p`` decided at ``phase``, one sample later."""


def check_controller(controller, params, observation: Observation, key) -> None:
    """The conformance check of a controller (``AssertionError`` naming what fails): it is a
    [`RecedingHorizon`][jaxmpc.protocol.RecedingHorizon], accepts ``params``, decides on ``observation`` inside the box
    with finite outputs of the documented shapes, the same under ``jit`` as eagerly, and its
    warm start keeps the plan's shape."""
    import jax.numpy as jnp

    assert isinstance(controller, RecedingHorizon), f"{type(controller).__name__} misses " \
        f"part of the protocol"
    controller.check_params(params)
    warm = controller.initial_guess()
    assert warm.shape == (controller.n_knots, controller.n_u), warm.shape
    eager = controller.decide_on(params, observation, warm, key)
    jitted = jax.jit(controller.decide_on)(params, observation, warm, key)
    for name, value in eager._asdict().items():
        assert np.allclose(np.asarray(value), np.asarray(getattr(jitted, name)),
                           rtol=1e-9, atol=1e-12, equal_nan=True), f"jit changes {name}"
    assert eager.u.shape == (controller.n_u,) and eager.p.shape == warm.shape
    assert eager.features.shape == (controller.n_features,), eager.features.shape
    assert np.all(np.asarray(eager.u) >= controller.u_lo - 1e-9)
    assert np.all(np.asarray(eager.u) <= controller.u_hi + 1e-9)
    assert np.isfinite(float(eager.predicted_cost)), "the decision's cost is not finite"
    assert int(eager.status) == 0, f"solver status {int(eager.status)}"
    shifted = controller.warm_start(eager.p, jnp.int32(0))
    assert shifted.shape == warm.shape
