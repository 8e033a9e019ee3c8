"""Closed-loop scenarios: which initial states, seeds and windows a run is judged on
(``[closed_loop]``, [`ClosedLoopConfig`][jaxmpc.scenarios.ClosedLoopConfig]), and the arrays they become
([`Scenarios`][jaxmpc.scenarios.Scenarios]). [`jaxmpc.scenario_runs`][jaxmpc.scenario_runs] builds and runs them for a prepared
[`Setup`][jaxmpc.pipeline_steps.Setup].
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from jaxmpc._lazy import jax
from jaxmpc._checks import (
    FINITE_BOX,
    MAX_CPU_DEVICES,
    MAX_SCENARIOS,
    SEED,
    at_least,
    check_settings,
    described,
    each,
    finite_positive,
    optional,
    setting,
)


def _windows(windows, name, _) -> None:
    for window in windows:
        if len(window) != 2 or not window[0] < window[1]:
            raise ValueError(f"{name} must be [start, end] pairs with start < end; "
                             f"got {window!r}")


@dataclasses.dataclass(frozen=True)
class ClosedLoopConfig:
    """Closed-loop scenarios (``[closed_loop]``): ``t_final`` time units from each initial
    state, once per seed.

    The initial states are ``initial_states`` (empty: the plant spec's), plus a grid over the
    box ``[state_lo, state_hi]``, plus ``n_random_states`` uniform draws from that box.

    Attributes:
        t_final: length of each closed loop, in time units.
        seed: draws the warm-up input and the search keys (and the random states unless
            ``state_seed``).
        initial_states: listed initial states ``(S, n_x)``; empty: the plant spec's (when no
            grid or random states are asked for).
        state_grid: points per state coordinate of a grid over the box.
        n_random_states: uniform draws from the box.
        state_lo: the box's lower corner (empty: the plant spec's).
        state_hi: the box's upper corner (empty: the plant spec's).
        seeds: run every state once per seed (empty: ``seed`` alone).
        chunk_size: run the scenarios this many at a time (memory); 0: all at once. It is
            rounded up to one wave per device, so that every core computes in every chunk
            ([`jaxmpc.closed_loop.chunk_of_waves`][jaxmpc.closed_loop.chunk_of_waves]); the decisions do not depend on it.
        windows: the ``[start, end]`` time windows the report averages over (empty: the
            spec's, else the second half of the run).
        state_seed: seeds the random states alone (``None``: ``seed``), so that a study keeps
            its states while the run's seeds change.
        cpu_devices: JAX CPU devices the scenarios are dealt to (0: one per core;
            [`jaxmpc.closed_loop.use_cpu_cores`][jaxmpc.closed_loop.use_cpu_cores]), set by ``jaxmpc run`` and ``jaxmpc
            study`` before the process's first JAX computation (a library caller does it the
            same way). The decisions do not depend on it.
        device_batch: scenarios per wave, the shape each device computes at a time (0: the
            scenarios split in one wave per CPU core, of at most 128 scenarios each,
            [`jaxmpc.closed_loop.default_device_batch`][jaxmpc.closed_loop.default_device_batch]). The decisions depend on it,
            not on ``cpu_devices`` or ``chunk_size``.
    """

    # The warm-up part of t_final's constraint is checked with the horizon (closed_loop_checks).
    t_final: float = setting(10.0, described(
        "finite, longer than the horizon's warm-up",
        lambda value, name, _: finite_positive(value, name)))
    seed: int = setting(1, SEED)
    initial_states: tuple[tuple[float, ...], ...] = ()
    state_grid: tuple[int, ...] = setting((), each(at_least(1, cap=MAX_SCENARIOS),
                                                   "one count >= 1 per coordinate"))
    n_random_states: int = setting(0, at_least(0, cap=MAX_SCENARIOS))
    # The box's order (lo <= hi) is checked with the plant's coordinates (scenario_states).
    state_lo: tuple[float, ...] = setting((), described("finite, <= state_hi",
                                                         FINITE_BOX.check))
    state_hi: tuple[float, ...] = setting((), FINITE_BOX)
    seeds: tuple[int, ...] = setting((), each(SEED))
    chunk_size: int = setting(0, SEED)
    windows: tuple[tuple[float, ...], ...] = setting((), described("start < end", _windows))
    state_seed: int | None = setting(None, optional(SEED))
    cpu_devices: int = setting(0, at_least(0, cap=MAX_CPU_DEVICES))
    device_batch: int = setting(0, SEED)

    def __post_init__(self):
        check_settings(self)
        n_states = (len(self.initial_states) + math.prod(self.state_grid or (0,))
                    + self.n_random_states)
        if n_states * len(self.scenario_seeds()) > MAX_SCENARIOS:
            raise ValueError(f"{n_states:,} initial states x {len(self.scenario_seeds())} "
                             f"seed(s) is more than the cap of {MAX_SCENARIOS:,} scenarios "
                             f"(initial_states, state_grid, n_random_states, seeds)")

    def scenario_states(self, spec) -> np.ndarray:
        """All initial states ``(S, n_x)`` for the plant ``spec``: the listed ones (or the
        spec's), then the grid, then the draws; ``ValueError`` naming ``closed_loop.*``."""
        n_x = spec.plant.n_x
        listed = self.initial_states or (spec.initial_states
                                         if not (self.state_grid or self.n_random_states)
                                         else ())
        parts = [spec.plant.check_state(listed, "closed_loop.initial_states")] if listed else []
        if self.state_grid or self.n_random_states:
            lo = np.asarray(self.state_lo or spec.state_lo, float)
            hi = np.asarray(self.state_hi or spec.state_hi, float)
            if lo.shape != (n_x,) or hi.shape != (n_x,) or not np.all(lo <= hi):
                raise ValueError(f"closed_loop.state_lo / state_hi must be a box of {n_x} "
                                 f"coordinates (lo <= hi) for a grid or random states (the "
                                 f"plant spec gives none); got {lo.tolist()}, {hi.tolist()}")
            if self.state_grid:
                if len(self.state_grid) != n_x:
                    raise ValueError(f"closed_loop.state_grid needs one count per state "
                                     f"coordinate ({n_x}); got {list(self.state_grid)!r}")
                axes = [np.linspace(a, b, n) for a, b, n in zip(lo, hi, self.state_grid)]
                parts.append(np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, n_x))
            if self.n_random_states:
                rng = np.random.default_rng(
                    self.seed if self.state_seed is None else self.state_seed)
                parts.append(rng.uniform(lo, hi, size=(self.n_random_states, n_x)))
        if not parts:
            raise ValueError("closed_loop: no initial states (initial_states is empty, the "
                             "plant spec gives none, and no state_grid or n_random_states)")
        return np.concatenate(parts)

    def scenario_seeds(self) -> tuple[int, ...]:
        return self.seeds or (self.seed,)

    def report_windows(self, spec) -> list[tuple[float, float]]:
        """The windows clipped to the run (``[0, t_final]`` if none is left)."""
        t = self.t_final
        windows = self.windows or spec.windows or ((0.5 * t, t),)
        clipped = [(float(a), float(min(b, t))) for a, b in windows if min(b, t) > a]
        return clipped or [(0.0, t)]



class Scenarios(NamedTuple):
    """The closed-loop scenarios of a config: ``S`` initial states times the seeds."""

    x0s: jax.Array  # (B, n_x), B = S * n_seeds, seed-major
    warmup: jax.Array  # (B, N, n_u)
    keys: jax.Array  # (B,) search keys
    seeds: np.ndarray  # (B,) the seed of each scenario

    @property
    def initial_states(self) -> list[list[float]]:
        return np.asarray(self.x0s).tolist()
