"""The closed loop: plant + controller as one ``lax.scan``, ``vmap``-ed over scenarios.

Sample ``k``: measure ``y[k] = output(x[k])``; if ``k < N`` apply the warm-up input (the
buffer of past measurements is not full yet, paper section 5), else decide with the
controller; then ``x[k+1] = step(x[k], u[k])``. The warm-up and the controlled phase are two
scans, so the warm-up samples cost no optimisation.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc.controller import Controller
from jaxmpc.plant import PLANT_OK, PLANT_SOLVE_FAILED, Plant


class Guard(NamedTuple):
    """When to distrust a decision, and what to apply instead (traced numbers).

    The drift score of a decision is ``max_i d_i`` with
    ``d_i = max(0, lo_i - f_i, f_i - hi_i) / (hi_i - lo_i)``: how far the regressor ``f`` lies
    outside the training features' range ``[lo, hi]``, in units of that range. A decision is
    overridden by ``fallback`` when its drift score exceeds ``threshold``, its predicted cost
    is not finite, or the solver reports a failure. ``fallback: (n_u,)``; NaN entries mean
    "the last input that was not overridden".
    """

    feature_lo: jax.Array
    feature_hi: jax.Array
    threshold: jax.Array
    fallback: jax.Array

    @staticmethod
    def disabled(n_features: int, n_u: int) -> "Guard":
        """No drift limit; non-finite or failed decisions still fall back to the last input."""
        return Guard(jnp.full(n_features, -jnp.inf), jnp.full(n_features, jnp.inf),
                     jnp.asarray(jnp.inf), jnp.full(n_u, jnp.nan))

    @staticmethod
    def from_features(features, threshold: float, fallback=None, n_u: int = 1) -> "Guard":
        """The training features' range ``features: (n_rows, n_features)``; raises
        ``ValueError`` for a negative or NaN threshold."""
        if not threshold >= 0:
            raise ValueError(f"drift threshold must be >= 0; got {threshold!r}")
        features = np.asarray(features)
        fb = np.full(n_u, np.nan) if fallback is None else np.atleast_1d(
            np.asarray(fallback, float))
        if fb.shape != (n_u,):
            raise ValueError(f"fallback must have shape ({n_u},); got {fb.shape}")
        return Guard(jnp.asarray(features.min(0)), jnp.asarray(features.max(0)),
                     jnp.asarray(float(threshold)), jnp.asarray(fb))


def drift_score(guard: Guard, features):
    """Per-feature drift ``(n_features,)`` of a regressor, see :class:`Guard`."""
    width = guard.feature_hi - guard.feature_lo
    width = jnp.where(jnp.isfinite(width) & (width > 0), width, 1.0)
    outside = jnp.maximum(0.0, jnp.maximum(guard.feature_lo - features,
                                           features - guard.feature_hi))
    return outside / width


class GuardedInput(NamedTuple):
    """The input to apply after the guard has looked at a decision."""

    u: jax.Array  # (n_u,) the decision's input, or the fallback
    last_good_u: jax.Array  # (n_u,) the last input that was not overridden
    drift: jax.Array  # () drift score of the decision
    feature_drift: jax.Array  # (n_features,)
    distrusted: jax.Array  # () bool: the fallback was applied


def guard_decision(guard: Guard, decision, last_good_u) -> GuardedInput:
    """Apply ``guard`` to a :class:`~jaxmpc.controller.Decision` (pure, jit-able): the
    fallback replaces a decision that drifts too far, has a non-finite predicted cost or
    input, or whose solver failed."""
    feature_drift = drift_score(guard, decision.features)
    drift = jnp.max(feature_drift)
    distrusted = ((drift > guard.threshold) | ~jnp.isfinite(decision.predicted_cost)
                  | (decision.status != 0) | ~jnp.all(jnp.isfinite(decision.u)))
    fallback = jnp.where(jnp.isnan(guard.fallback), last_good_u, guard.fallback)
    u = jnp.where(distrusted, fallback.astype(decision.u.dtype), decision.u)
    return GuardedInput(u, jnp.where(distrusted, last_good_u, decision.u), drift,
                        feature_drift, distrusted)


class ClosedLoopResult(NamedTuple):
    """Trajectories of one scenario (a leading ``B`` axis when batched).

    ``x: (T+1, n_x)``, ``y: (T, n_y)``, ``u: (T, n_u)``, ``predicted_cost: (T,)`` (NaN during
    warm-up), ``n_evals: (T,)`` surrogate evaluations per step, ``solver_status: (T,)``,
    ``plant_status: ()`` worst plant status over the run, ``drift: (T,)`` drift score of each
    decision (0 during warm-up), ``feature_drift: (T, n_features)`` per feature,
    ``guarded: (T,)`` True where the guard replaced the decision by its fallback,
    ``realised_cost: (T,)`` the cost actually incurred over the next ``N`` samples (NaN where
    those samples are not in the run, or no cost was given).
    """

    x: jax.Array
    y: jax.Array
    u: jax.Array
    predicted_cost: jax.Array
    n_evals: jax.Array
    solver_status: jax.Array
    plant_status: jax.Array
    drift: jax.Array
    feature_drift: jax.Array
    guarded: jax.Array
    realised_cost: jax.Array


def realised_costs(cost: Callable, y, u, horizon: int):
    """``cost(y[k+1..k+N], u[k..k+N-1])`` for every ``k`` with ``k + N < T``, NaN after."""
    n_steps = y.shape[0]
    ks = jnp.arange(n_steps)

    def one(k):
        k = jnp.minimum(k, n_steps - horizon - 1)
        return cost(jax.lax.dynamic_slice_in_dim(y, k + 1, horizon),
                    jax.lax.dynamic_slice_in_dim(u, k, horizon))

    values = jax.vmap(one)(ks)
    return jnp.where(ks + horizon < n_steps, values, jnp.nan)


def closed_loop(plant: Plant, controller: Controller, params, x0, warmup_u, key, n_steps: int,
                guard: Guard | None = None, cost: Callable | None = None):
    """One closed-loop run (write for one instance; see :func:`batched_closed_loop`).

    Args:
        params: surrogate parameters.
        x0: ``(n_x,)`` initial state.
        warmup_u: ``(N, n_u)`` inputs applied while the buffer fills.
        key: randomness of the multi-start search.
        n_steps: ``T >= N`` total samples (static).
        guard: drift limit and fallback (:class:`Guard`); default: no drift limit.
        cost: the horizon cost, to record the realised cost next to the predicted one.
    """
    horizon = controller.settings.horizon
    if n_steps < horizon:
        raise ValueError(f"n_steps must be >= horizon N={horizon}; got {n_steps}")
    dtype = x0.dtype
    if guard is None:
        guard = Guard.disabled(controller.n_features, controller.n_u)

    def warmup_body(carry, u_k):
        x, status = carry
        y_k = plant.output(x)
        x_next, step_status = plant.step(x, u_k)
        return (x_next, jnp.maximum(status, step_status)), (x, y_k)

    (x, plant_status), (x_warm, y_warm) = jax.lax.scan(
        warmup_body, (x0, jnp.int32(PLANT_OK)), warmup_u
    )

    def control_body(carry, key_k):
        x, y_buffer, u_buffer, warm_p, last_good_u, status = carry
        y_k = plant.output(x)
        y_buffer = jnp.concatenate([y_buffer[1:], y_k[None]], axis=0)
        decision = controller.decide(params, y_buffer, u_buffer, warm_p, key_k)
        guarded = guard_decision(guard, decision, last_good_u)
        u_k = guarded.u
        x_next, step_status = plant.step(x, u_k)
        carry = (
            x_next,
            y_buffer,
            jnp.concatenate([u_buffer[1:], u_k[None]], axis=0),
            controller.warm_start(decision.p),
            guarded.last_good_u,
            jnp.maximum(status, step_status),
        )
        out = (x, y_k, u_k, decision.predicted_cost, decision.n_evals, decision.status,
               guarded.drift, guarded.feature_drift, guarded.distrusted)
        return carry, out

    keys = jax.random.split(key, n_steps - horizon)
    warmup_u = warmup_u.astype(dtype)
    init = (x, y_warm, warmup_u, controller.initial_guess().astype(dtype), warmup_u[-1],
            plant_status)
    (x_last, *_, plant_status), outs = jax.lax.scan(control_body, init, keys)
    x_ctl, y_ctl, u_ctl, cost_ctl, evals_ctl, status_ctl, drift_ctl, fdrift_ctl, guard_ctl = outs
    y = jnp.concatenate([y_warm, y_ctl], axis=0)
    u = jnp.concatenate([warmup_u, u_ctl], axis=0)
    realised = (realised_costs(cost, y, u, horizon) if cost is not None
                else jnp.full((n_steps,), jnp.nan, dtype))
    realised = realised.at[:horizon].set(jnp.nan)  # no decision was made there
    return ClosedLoopResult(
        x=jnp.concatenate([x_warm, x_ctl, x_last[None]], axis=0),
        y=y,
        u=u,
        predicted_cost=jnp.concatenate([jnp.full((horizon,), jnp.nan, dtype), cost_ctl]),
        n_evals=jnp.concatenate([jnp.zeros((horizon,), jnp.int32), evals_ctl]),
        solver_status=jnp.concatenate([jnp.zeros((horizon,), jnp.int32), status_ctl]),
        plant_status=plant_status,
        drift=jnp.concatenate([jnp.zeros((horizon,), dtype), drift_ctl]),
        feature_drift=jnp.concatenate(
            [jnp.zeros((horizon, controller.n_features), dtype), fdrift_ctl]),
        guarded=jnp.concatenate([jnp.zeros((horizon,), bool), guard_ctl]),
        realised_cost=realised,
    )


def _memory_bytes(compiled) -> int | None:
    """Arguments + outputs + temporaries of a compiled computation (XLA's own accounting)."""
    try:
        stats = compiled.memory_analysis()
        return int(stats.argument_size_in_bytes + stats.output_size_in_bytes
                   + stats.temp_size_in_bytes)
    except Exception:  # not every backend reports it
        return None


class BatchedClosedLoop:
    """Closed loops from many initial states as one jit-compiled, ``vmap``-ed computation.

    Call it as ``run(params, x0s: (B, n_x), warmup_u: (B, N, n_u), keys: (B,), guard=None)``
    -> :class:`ClosedLoopResult` with a leading ``B`` axis. ``guard`` (one :class:`Guard`
    shared by all scenarios) and the surrogate are traced, so changing their numbers does not
    recompile; shapes (``B``, horizon, knots, ...) are static.

    With several JAX devices (GPUs, TPU cores, or CPU devices under
    ``XLA_FLAGS=--xla_force_host_platform_device_count=K``) the scenario axis is sharded over
    all of them: ``B`` is padded to a multiple of the device count (repeating the last
    scenario) and the padding is dropped from the result. Scenarios are independent, so the
    sharded run gives the same numbers as one device. :func:`run_in_chunks` runs a large batch
    in chunks of a fixed size (one compilation) when it does not fit in memory at once.
    """

    def __init__(self, plant: Plant, controller: Controller, n_steps: int,
                 cost: Callable | None = None, devices=None):
        self.plant, self.controller, self.n_steps, self.cost = plant, controller, n_steps, cost
        self.devices = list(jax.devices() if devices is None else devices)
        self._mesh = jax.sharding.Mesh(np.array(self.devices), ("scenario",))

        def run(params, x0s, warmup_u, keys, guard):
            return jax.vmap(
                lambda x0, w, k: closed_loop(plant, controller, params, x0, w, k, n_steps,
                                             guard, cost)
            )(x0s, warmup_u, keys)

        self._jitted = jax.jit(run)

    @property
    def n_devices(self) -> int:
        return len(self.devices)

    def _guard(self, guard):
        return guard if guard is not None else Guard.disabled(self.controller.n_features,
                                                              self.controller.n_u)

    def _place(self, x0s, warmup_u, keys):
        """Pad the scenario axis to a multiple of the device count and shard it."""
        n = x0s.shape[0]
        if not (warmup_u.shape[0] == n and keys.shape[0] == n):
            raise ValueError(f"x0s, warmup_u and keys need the same number of scenarios; got "
                             f"{x0s.shape[0]}, {warmup_u.shape[0]}, {keys.shape[0]}")
        pad = (-n) % self.n_devices
        arrays = [jnp.asarray(a) for a in (x0s, warmup_u, keys)]
        if pad:
            arrays = [jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]) for a in arrays]
        if self.n_devices > 1:
            sharding = jax.sharding.NamedSharding(self._mesh,
                                                  jax.sharding.PartitionSpec("scenario"))
            arrays = [jax.device_put(a, sharding) for a in arrays]
        return arrays, n

    def __call__(self, params, x0s, warmup_u, keys, guard=None) -> ClosedLoopResult:
        self.controller.check_params(params)
        (x0s, warmup_u, keys), n = self._place(x0s, warmup_u, keys)
        result = self._jitted(params, x0s, warmup_u, keys, self._guard(guard))
        return jax.tree_util.tree_map(lambda a: a[:n], result)

    def compile(self, params, x0s, warmup_u, keys, guard=None) -> Callable:
        """Compile ahead of time for these shapes; returns a callable with the same signature
        as the run itself (padding and sharding included), which does not recompile."""
        self.controller.check_params(params)
        placed, _ = self._place(x0s, warmup_u, keys)
        compiled = self._jitted.lower(params, *placed, self._guard(guard)).compile()

        def call(params, x0s, warmup_u, keys, guard=None) -> ClosedLoopResult:
            (x0s, warmup_u, keys), n = self._place(x0s, warmup_u, keys)
            result = compiled(params, x0s, warmup_u, keys, self._guard(guard))
            return jax.tree_util.tree_map(lambda a: a[:n], result)

        call.memory_bytes = _memory_bytes(compiled)
        return call


def run_in_chunks(run: Callable, params, x0s, warmup_u, keys, guard=None,
                  chunk_size: int | None = None, progress: bool = False) -> ClosedLoopResult:
    """Call ``run`` (a :class:`BatchedClosedLoop` or its ``compile``-d form) on ``chunk_size``
    scenarios at a time, the last chunk padded so that one compilation serves all chunks, and
    concatenate the results on the host (NumPy arrays)."""
    n = x0s.shape[0]
    chunk = min(int(chunk_size) if chunk_size else n, n)
    if chunk < 1:
        raise ValueError(f"chunk_size must be >= 1; got {chunk_size!r}")
    from tqdm.auto import tqdm

    pieces = []
    starts = range(0, n, chunk)
    for a in tqdm(starts, desc=f"closed loop, {chunk} scenarios per chunk",
                  disable=not progress or len(starts) == 1):
        idx = np.minimum(np.arange(a, a + chunk), n - 1)  # pad the last chunk
        result = jax.block_until_ready(run(params, x0s[idx], warmup_u[idx], keys[idx], guard))
        keep = min(chunk, n - a)
        pieces.append(jax.tree_util.tree_map(lambda v: np.asarray(v)[:keep], result))
    return jax.tree_util.tree_map(lambda *v: np.concatenate(v), *pieces)


def batched_closed_loop(plant: Plant, controller: Controller, n_steps: int,
                        cost: Callable | None = None, devices=None) -> BatchedClosedLoop:
    """A jit-compiled ``run(params, x0s: (B, n_x), warmup_u: (B, N, n_u), keys: (B,),
    guard=None)`` over all scenarios at once, sharded over ``devices`` (default: all JAX
    devices); see :class:`BatchedClosedLoop`. ``cost`` records the realised horizon cost."""
    return BatchedClosedLoop(plant, controller, n_steps, cost, devices)


def failed_scenarios(result: ClosedLoopResult, initial_states=None) -> list[dict]:
    """At the Python edge: which scenarios of a batched result failed, and why.

    Returns one ``{"scenario", "initial_state", "reason"}`` dict per failed scenario; the other
    scenarios' trajectories are intact (failure is data inside the loop, never an exception).
    """
    plant_status = np.asarray(result.plant_status)
    y = np.asarray(result.y)
    out = []
    for i in range(plant_status.shape[0]):
        reasons = []
        if plant_status[i] == PLANT_SOLVE_FAILED:
            reasons.append("plant solve failed (non-finite state or integrator failure)")
        if not np.all(np.isfinite(y[i])):
            first = int(np.argmax(~np.isfinite(y[i]).all(-1)))
            reasons.append(f"non-finite outputs from sample {first}")
        if reasons:
            x0 = None if initial_states is None else [float(v) for v in initial_states[i]]
            out.append({"scenario": i, "initial_state": x0, "reason": "; ".join(reasons)})
    return out
