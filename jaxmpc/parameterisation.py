"""Parameterisations of the future input by its values at a few knots (paper Fig. 5).

The decision ``p: (n_knots, n_u)`` holds the input values at knot indices
``knots = (k_0 = 0 < k_1 < ... )`` inside the horizon ``N``. The profile ``u: (N, n_u)``
either interpolates linearly between knots (``kind="linear"``, the paper's) or holds each
knot value until the next knot (``kind="constant"``: free values over a coarse grid, the
form that can express a short pulse at the top of the box); both are constant after the last
knot and linear in ``p``: ``u = A @ p`` with ``A = interpolation_matrix(knots, N, kind=...)``.

Blocks of equal width ``b`` can be *anchored in time* (``aligned=True``, move blocking with a
time-varying first block, Cagienard et al., "Move blocking strategies in receding horizon
control", J. Process Control 2007): at phase ``phi = k mod b`` the first block holds
``b - phi`` samples and the others ``b``, so the block edges stay at the same instants while
the horizon slides. The plan one sample later is then exactly a plan of the same form (the
same blocks at phase ``phi + 1``, or the blocks moved by one at the phase's wrap), where the
fixed grid's shifted plan is its own unshifted plan: a held block of ``b`` samples delayed by
one is the same block.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmpc._lazy import jnp
from jaxmpc._checks import described, positive_int, setting


def check_knots(knots, horizon: int) -> tuple[int, ...]:
    """Validate knot indices: integers, strictly increasing, starting at 0, inside ``[0, N)``."""
    try:
        values = tuple(int(k) for k in knots)
    except (TypeError, ValueError) as err:
        raise ValueError(f"knots must be a sequence of integers; got {knots!r}") from err
    if any(int(k) != k for k in knots):
        raise ValueError(f"knots must be integers; got {knots!r}")
    if len(values) == 0:
        raise ValueError(f"knots must not be empty; got {knots!r}")
    if values[0] != 0:
        raise ValueError(f"knots must start at 0 (the applied input); got {knots!r}")
    if any(b <= a for a, b in zip(values, values[1:])):
        raise ValueError(f"knots must be strictly increasing; got {knots!r}")
    if values[-1] >= horizon:
        raise ValueError(f"knots must lie inside the horizon [0, {horizon}); got {knots!r}")
    return values


PROFILE_KINDS = ("linear", "constant")


def check_profile_kind(kind: str) -> str:
    """Raise ``ValueError`` unless ``kind`` is one of `PROFILE_KINDS`."""
    if kind not in PROFILE_KINDS:
        raise ValueError(f"profile must be one of {PROFILE_KINDS}; got {kind!r}")
    return kind


def interpolation_matrix(knots, horizon: int, offset: int = 0,
                         kind: str = "linear", phase: int = 0) -> np.ndarray:
    """``A: (N, n_knots)`` with ``profile[i] = A[i] @ p`` evaluated at sample ``i + offset``.

    ``offset = 1`` gives the shifted profile used to warm-start the next decision. ``phase``
    moves the knots ``phase`` samples earlier (knot ``j`` at ``max(0, knots[j] - phase)``):
    the blocks of an aligned profile ([`InputProfile`][jaxmpc.parameterisation.InputProfile]) at that phase.
    """
    check_profile_kind(kind)
    positive_int(horizon, "horizon (N)")
    knots = np.asarray(check_knots(knots, horizon), dtype=float)
    samples = np.arange(horizon, dtype=float) + offset + phase
    matrix = np.zeros((horizon, knots.size))
    if kind == "constant":
        segment = np.searchsorted(knots, samples, side="right") - 1  # last knot <= sample
        matrix[np.arange(horizon), np.clip(segment, 0, knots.size - 1)] = 1.0
        return matrix
    for j in range(knots.size):
        unit = np.zeros(knots.size)
        unit[j] = 1.0
        # np.interp holds the end values constant outside the knots, as required.
        matrix[:, j] = np.interp(samples, knots, unit)
    return matrix


def piecewise_linear_profile(p, knots, horizon: int, kind: str = "linear"):
    """The profile ``(N, n_u)`` for knot values ``p: (n_knots, n_u)``."""
    if jnp.ndim(p) != 2 or jnp.shape(p)[0] != len(tuple(knots)):
        raise ValueError(f"p must have shape (n_knots={len(tuple(knots))}, n_u); "
                         f"got {jnp.shape(p)}")
    return jnp.asarray(interpolation_matrix(knots, horizon, kind=kind)) @ p


@dataclasses.dataclass(frozen=True)
class InputProfile:
    """The parameterisation of the future input, shared by the data-driven
    [`Controller`][jaxmpc.controller.Controller] and the perfect-model
    [`ModelController`][jaxmpc.model_controller.ModelController].

    Attributes:
        horizon: ``N``.
        knots: knot indices (start at 0, strictly increasing, inside ``[0, N)``). ``None``
            (the default) is the ramp ``(0, N - 1)``: the applied input and the end of the
            horizon. A default relative to the horizon suits a plant nobody tuned: with a knot
            near the start only, the horizon cost depends on the mean of the future input,
            which the applied first value barely moves, so the applied input would be noise.
        kind: ``"linear"`` (the paper's interpolation) or ``"constant"`` (each knot value held
            until the next knot).
        aligned: anchor the blocks in time (see the module docstring): needs
            ``kind="constant"`` and knots ``0, b, 2b, ...`` of one width ``b >= 2``. The
            decision then depends on the phase ``k mod b`` (`n_phases` of them), which
            the receding-horizon loop carries ([`PlanState`][jaxmpc.receding_horizon.PlanState]).

    Raises:
        ValueError: bad knots (named), an unknown kind, or ``aligned`` without equal blocks.
    """

    horizon: int = 100
    knots: tuple[int, ...] | None = None
    kind: str = setting("linear", described("one of `PROFILE_KINDS`",
                                             lambda value, _name, _: check_profile_kind(value)))
    aligned: bool = False

    def __post_init__(self):
        positive_int(self.horizon, "horizon (N)")
        knots = (0, self.horizon - 1) if self.knots is None else self.knots
        if self.horizon == 1:
            knots = (0,) if self.knots is None else knots
        object.__setattr__(self, "knots", check_knots(knots, self.horizon))
        check_profile_kind(self.kind)
        if not isinstance(self.aligned, bool):
            raise ValueError(f"aligned must be true or false; got {self.aligned!r}")
        if self.aligned:
            widths = set(np.diff(self.knots).tolist())
            if self.kind != "constant" or len(widths) != 1 or widths == {1}:
                raise ValueError(
                    f"aligned needs kind='constant' and knots 0, b, 2b, ... of one width "
                    f"b >= 2; got kind={self.kind!r}, knots={self.knots!r}")

    @property
    def n_knots(self) -> int:
        return len(self.knots)

    @property
    def n_phases(self) -> int:
        """How many phases the decision has: the block width if aligned, else 1."""
        return self.knots[1] - self.knots[0] if self.aligned else 1

    def matrix(self, offset: int = 0, phase: int = 0) -> np.ndarray:
        """``A: (N, n_knots)``, the profile ``A @ p`` at samples ``i + offset``, at ``phase``
        (``0 <= phase < n_phases``)."""
        return interpolation_matrix(self.knots, self.horizon, offset, self.kind,
                                    self.check_phase(phase))

    def matrices(self) -> np.ndarray:
        """``(n_phases, N, n_knots)``: `matrix` at every phase."""
        return np.stack([self.matrix(phase=phase) for phase in range(self.n_phases)])

    def shift(self, phase: int = 0) -> np.ndarray:
        """``(n_knots, n_knots)``: knot values, at the next phase, of the plan at ``phase``
        one sample later (the warm start)."""
        later = self.matrix(offset=1, phase=phase)  # checks the phase
        starts = np.maximum(np.asarray(self.knots) - (phase + 1) % self.n_phases, 0)
        return later[starts]

    def shifts(self) -> np.ndarray:
        """``(n_phases, n_knots, n_knots)``: `shift` at every phase."""
        return np.stack([self.shift(phase) for phase in range(self.n_phases)])

    def check_phase(self, phase) -> int:
        """``phase`` as an int; ``ValueError`` unless it is an integer in ``[0, n_phases)``."""
        if (isinstance(phase, bool) or not isinstance(phase, (int, np.integer))
                or not 0 <= phase < self.n_phases):
            raise ValueError(f"phase must be an integer in [0, {self.n_phases}); got {phase!r}")
        return int(phase)

    def box(self, u_lo, u_hi) -> tuple[np.ndarray, np.ndarray]:
        """The input box tiled over the knots: flat ``(n_knots * n_u,)`` bounds."""
        return np.tile(u_lo, self.n_knots), np.tile(u_hi, self.n_knots)

    def initial_guess(self, u_lo, u_hi) -> np.ndarray:
        """The box centre at every knot, ``(n_knots, n_u)``."""
        return np.tile(0.5 * (np.asarray(u_lo) + np.asarray(u_hi)), (self.n_knots, 1))

    def __call__(self, p):
        """The profile ``(N, n_u)`` of knot values ``p: (n_knots, n_u)``."""
        return jnp.asarray(self.matrix(), p.dtype) @ p
