"""Controllers for a plant that runs outside Python's loop, learned from recorded data.

:func:`load_recording` reads ``y`` and ``u`` columns from a CSV or NPZ file;
:class:`LiveController` is called once per sample with the latest measurements,
``u = controller(y_past, u_past)``, and keeps its own warm start and random key between
calls. It runs the same jitted decision (and guard) as the batched closed loop, so a plant
driven step by step gets the same inputs as :func:`jaxmpc.closed_loop.closed_loop`.

Latency: one decision is a small computation, and on a multi-core CPU XLA splits it over its
thread pool, whose hand-offs then cost more than the work (and vary with the other cores'
load). A real-time controller process is best pinned to one core before JAX starts, e.g.
``taskset -c 2 python my_loop.py`` or ``os.sched_setaffinity(0, {2})`` before the first JAX
computation (``python -m benchmarks`` measures both; see the README, "Speed and scale").
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._checks import as_signal
from jaxmpc.controller import Controller
from jaxmpc.guard import Guard
from jaxmpc.receding_horizon import PlanState, receding_horizon_step


def load_recording(path: str | Path, y_columns: Sequence[str], u_columns: Sequence[str]):
    """``(y: (T, n_y), u: (T, n_u))`` from a CSV file with a header row, or an NPZ file.

    In a CSV the named columns are read; in an NPZ each name is an array of shape ``(T,)``.

    Raises:
        ValueError: a missing file or column (named), a non-numeric or empty cell (row and
            column named), NaN/inf values, or columns of different lengths.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"recording not found: {str(path)!r}")
    names = list(y_columns) + list(u_columns)
    if path.suffix == ".npz":
        with np.load(path) as data:
            missing = [n for n in names if n not in data.files]
            if missing:
                raise ValueError(f"{path.name}: missing column(s) {missing}; has {data.files}")
            columns = {n: np.asarray(data[n], dtype=float) for n in names}
    else:
        lines = path.read_text().strip().splitlines()
        if len(lines) < 2:
            raise ValueError(f"{path.name}: needs a header row and at least one data row")
        header = [h.strip() for h in lines[0].split(",")]
        missing = [n for n in names if n not in header]
        if missing:
            raise ValueError(f"{path.name}: missing column(s) {missing}; header is {header}")
        index = {n: header.index(n) for n in names}
        columns = {n: np.empty(len(lines) - 1) for n in names}
        for row, line in enumerate(lines[1:], start=2):
            cells = line.split(",")
            for n, j in index.items():
                try:
                    columns[n][row - 2] = float(cells[j])
                except (ValueError, IndexError):
                    cell = cells[j] if j < len(cells) else ""
                    raise ValueError(f"{path.name}: row {row}, column {n!r}: not a number: "
                                     f"{cell!r}") from None
    lengths = {n: c.shape for n, c in columns.items()}
    if len({s for s in lengths.values()}) != 1:
        raise ValueError(f"{path.name}: columns have different shapes {lengths}")
    y = as_signal(np.stack([columns[n] for n in y_columns], axis=1), f"{path.name} y columns")
    u = as_signal(np.stack([columns[n] for n in u_columns], axis=1), f"{path.name} u columns")
    return y, u


class LiveController:
    """Step-by-step controller: ``u = controller(y_past, u_past)``.

    Args:
        controller: from :func:`jaxmpc.make_controller`.
        params: surrogate parameters.
        key: ``jax.random`` key for the multi-start search (split once per call, as the
            batched closed loop does).
        guard: optional :class:`~jaxmpc.closed_loop.Guard`.

    Call with ``y_past: (N, n_y)`` = the last ``N`` measurements including the current one,
    ``u_past: (N, n_u)`` = the last ``N`` applied inputs. Returns ``u: (n_u,)`` (NumPy). The
    latest decision's diagnostics are in :attr:`last`.
    """

    def __init__(self, controller: Controller, params, key, guard: Guard | None = None):
        controller.check_params(params)
        self.controller = controller
        self.params = params
        self.guard = guard if guard is not None else Guard.disabled(controller.n_features,
                                                                    controller.n_u)
        self.warm_p = controller.initial_guess()
        self.last_good_u = None
        self.last = None
        self._key = key
        self._decide = jax.jit(self._step)

    def _step(self, params, guard, y_past, u_past, warm_p, last_good_u, key):
        plan, decision, guarded = receding_horizon_step(
            self.controller, params, guard, PlanState(warm_p, last_good_u), (y_past, u_past),
            key)
        return plan.warm_p, decision, guarded

    def __call__(self, y_past, u_past, key=None):
        """One decision; ``key`` overrides the controller's own key stream for this call."""
        c = self.controller
        y_past = as_signal(y_past, "y_past")
        u_past = as_signal(u_past, "u_past")
        expected = {"y_past": (c.settings.horizon, c.n_y), "u_past": (c.settings.horizon, c.n_u)}
        for name, arr in (("y_past", y_past), ("u_past", u_past)):
            if arr.shape != expected[name]:
                raise ValueError(f"{name} must have shape {expected[name]}; got {arr.shape}")
        if key is None:
            self._key, key = jax.random.split(self._key)
        last_good = u_past[-1] if self.last_good_u is None else self.last_good_u
        self.warm_p, decision, guarded = self._decide(
            self.params, self.guard, jnp.asarray(y_past), jnp.asarray(u_past), self.warm_p,
            jnp.asarray(last_good), key)
        self.last_good_u = guarded.last_good_u
        self.last = {"predicted_cost": float(decision.predicted_cost),
                     "n_evals": int(decision.n_evals), "drift": float(guarded.drift),
                     "guarded": bool(guarded.distrusted)}
        return np.asarray(guarded.u)
