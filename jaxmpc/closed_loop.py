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

from jaxmpc._checks import finite_array
from jaxmpc.protocol import Observation, RecedingHorizon
from jaxmpc.guard import Guard, GuardedInput, drift_score, guard_decision  # noqa: F401 (re-exported)
from jaxmpc.plant import PLANT_OK, PLANT_SOLVE_FAILED, Plant
from jaxmpc.receding_horizon import PlanState, initial_plan, receding_horizon_step


class ClosedLoopResult(NamedTuple):
    """Trajectories of one scenario (a leading ``B`` axis when batched).

    ``x: (T+1, n_x)``, ``y: (T, n_y)``, ``u: (T, n_u)``, ``predicted_cost: (T,)`` (NaN during
    warm-up), ``n_evals: (T,)`` surrogate evaluations per step, ``solver_status: (T,)``,
    ``plant_status: ()`` worst plant status over the run, ``drift: (T,)`` drift score of each
    decision (0 during warm-up), ``feature_drift: (T, n_features)`` per feature,
    ``guarded: (T,)`` True where the guard replaced the decision by its fallback,
    ``realised_cost: (T,)`` the cost actually incurred over the next ``N`` samples (NaN where
    those samples are not in the run, or no cost was given), ``trust_radius: (T,)`` the
    consistency guard's trust radius each decision searched in (1: the whole box; 1 during
    warm-up; see [`jaxmpc.consistency`][jaxmpc.consistency]).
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
    trust_radius: jax.Array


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


class LoopCarry(NamedTuple):
    """The scan carry of the controlled phase."""

    x: jax.Array  # (n_x,) plant state
    y_buffer: jax.Array  # (N, n_y) the last N measurements
    u_buffer: jax.Array  # (N, n_u) the last N applied inputs
    plan: PlanState  # warm start and last trusted input
    plant_status: jax.Array  # () worst plant status so far


def check_loop_inputs(plant: Plant, controller: RecedingHorizon, x0s, warmup_u, keys=None,
                      n_steps: int | None = None) -> None:
    """Raise ``ValueError`` (naming the argument) unless ``x0s: (B, n_x)`` is finite,
    ``warmup_u: (B, N, n_u)`` is finite and inside the box, ``keys`` holds ``B`` keys and
    ``n_steps >= N``; unbatched ``(n_x,)``, ``(N, n_u)`` and one key are checked alike
    when ``x0s`` is 1-D."""
    horizon = controller.horizon
    x0s = np.asarray(x0s)
    batched = x0s.ndim == 2
    lead = (x0s.shape[0],) if batched else ()
    if x0s.shape != lead + (plant.n_x,):
        raise ValueError(f"x0s must have shape (B, n_x={plant.n_x}) (x0: (n_x,)); "
                         f"got {x0s.shape}")
    finite_array(x0s, "x0s (initial states)")
    warmup = np.asarray(warmup_u)
    if warmup.shape != lead + (horizon, controller.n_u):
        raise ValueError(f"warmup_u must have shape {lead + (horizon, controller.n_u)} (one "
                         f"input per sample of the horizon N={horizon}); got {warmup.shape}")
    finite_array(warmup, "warmup_u")
    if np.any(warmup < controller.u_lo - 1e-12) or np.any(warmup > controller.u_hi + 1e-12):
        raise ValueError(f"warmup_u must lie in the input box [{controller.u_lo.tolist()}, "
                         f"{controller.u_hi.tolist()}]; got values in "
                         f"[{warmup.min()}, {warmup.max()}]")
    if keys is not None:
        shape = jnp.shape(keys)
        typed = jnp.issubdtype(jnp.asarray(keys).dtype, jax.dtypes.prng_key)
        expected = lead if typed else lead + (2,)
        if shape != expected:
            raise ValueError(f"keys must be {'B' if batched else 'one'} jax.random key(s), "
                             f"shape {expected}; got {shape} (split a key: "
                             f"jax.random.split(key, B))")
    if n_steps is not None and (isinstance(n_steps, bool) or not isinstance(n_steps, int)
                                or n_steps < horizon):
        raise ValueError(f"n_steps must be an integer >= horizon N={horizon}; got {n_steps!r}")


def closed_loop(plant: Plant, controller: RecedingHorizon, params, x0, warmup_u, key, n_steps: int,
                guard: Guard | None = None, cost: Callable | None = None):
    """One closed-loop run (write for one instance; see [`batched_closed_loop`][jaxmpc.closed_loop.batched_closed_loop]).

    Args:
        params: surrogate parameters.
        x0: ``(n_x,)`` initial state.
        warmup_u: ``(N, n_u)`` inputs applied while the buffer fills.
        key: randomness of the multi-start search.
        n_steps: ``T >= N`` total samples (static).
        guard: drift limit and fallback ([`Guard`][jaxmpc.guard.Guard]); default: no drift
            limit.
        cost: the horizon cost, to record the realised cost next to the predicted one and to
            score each decision online for the consistency guard (``guard.consistency``).

    Raises:
        ValueError: (at the Python edge, or at trace time under ``vmap``) arguments of the
            wrong shape, ``n_steps < N``, surrogate parameters of another feature width.
    """
    horizon = controller.horizon
    if not isinstance(x0, jax.core.Tracer):
        check_loop_inputs(plant, controller, x0, warmup_u, key, n_steps)
        controller.check_params(params)
    elif jnp.shape(warmup_u) != (horizon, controller.n_u) or jnp.shape(x0) != (plant.n_x,):
        raise ValueError(f"x0 must be ({plant.n_x},) and warmup_u ({horizon}, "
                         f"{controller.n_u}); got {jnp.shape(x0)}, {jnp.shape(warmup_u)}")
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

    def control_body(carry: LoopCarry, key_k):
        y_k = plant.output(carry.x)
        y_buffer = jnp.concatenate([carry.y_buffer[1:], y_k[None]], axis=0)
        # The buffers now hold y[k-N+1..k] and u[k-N..k-1]: the horizon of the decision made
        # N samples ago, whose realised cost the consistency guard scores.
        realised = None if cost is None else cost(y_buffer, carry.u_buffer)
        plan, decision, guarded = receding_horizon_step(
            controller, params, guard, carry.plan,
            Observation(y_buffer, carry.u_buffer, carry.x), key_k, realised)
        u_k = guarded.u
        x_next, step_status = plant.step(carry.x, u_k)
        out = (carry.x, y_k, u_k, decision.predicted_cost, decision.n_evals, decision.status,
               guarded.drift, guarded.feature_drift, guarded.distrusted, plan.trust.radius)
        next_carry = LoopCarry(x_next, y_buffer,
                          jnp.concatenate([carry.u_buffer[1:], u_k[None]], axis=0), plan,
                          jnp.maximum(carry.plant_status, step_status))
        return next_carry, out

    keys = jax.random.split(key, n_steps - horizon)
    warmup_u = warmup_u.astype(dtype)
    init = LoopCarry(x, y_warm, warmup_u, initial_plan(controller, warmup_u[-1]), plant_status)
    last, outs = jax.lax.scan(control_body, init, keys)
    x_last, plant_status = last.x, last.plant_status
    (x_ctl, y_ctl, u_ctl, cost_ctl, evals_ctl, status_ctl, drift_ctl, fdrift_ctl, guard_ctl,
     radius_ctl) = outs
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
        trust_radius=jnp.concatenate([jnp.ones((horizon,), dtype), radius_ctl]),
    )


def _memory_bytes(compiled) -> int | None:
    """Arguments + outputs + temporaries of a compiled computation (XLA's own accounting)."""
    try:
        stats = compiled.memory_analysis()
        return int(stats.argument_size_in_bytes + stats.output_size_in_bytes
                   + stats.temp_size_in_bytes)
    except Exception:  # not every backend reports it
        return None


def cores() -> int:
    """The CPU cores this process may use."""
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)


#: The largest default wave on CPU devices. A wave this size already keeps a core's vector
#: units busy (1,000 states of mlp_dof2 run as fast in waves of 125 as in waves of 500,
#: benchmarks/waves.json), and a bounded wave lets a chunk chosen for memory still hold one
#: wave per core, so that no core idles while the other computes.
MAX_CPU_WAVE = 128


def default_device_batch(n_scenarios: int, devices=None) -> int:
    """Scenarios per device per call when none is asked for: on CPU devices
    ``min(ceil(B / cores), MAX_CPU_WAVE)``, the same whatever the number of CPU devices the
    cores are split into and however the batch is chunked, so that a scenario's decisions
    depend on neither; on accelerators ``ceil(B / n_devices)``."""
    devices = list(jax.devices() if devices is None else devices)
    if devices[0].platform != "cpu":
        return max(1, -(-int(n_scenarios) // len(devices)))
    return max(1, min(-(-int(n_scenarios) // cores()), MAX_CPU_WAVE))


def chunk_of_waves(chunk_size: int, n_scenarios: int, wave: int, n_devices: int) -> int:
    """The scenarios one chunk of a batch holds: ``chunk_size`` (0: all of them) rounded up
    to whole rounds of ``wave`` scenarios on each of ``n_devices`` devices, so that every
    device computes in every chunk, and at most the whole batch in whole waves."""
    whole = -(-int(n_scenarios) // wave) * wave
    if not chunk_size:
        return whole
    per_round = wave * max(1, n_devices)
    return min(-(-int(chunk_size) // per_round) * per_round, whole)


class Placed(NamedTuple):
    """A batch laid out for [`BatchedClosedLoop`][jaxmpc.closed_loop.BatchedClosedLoop]: ``waves`` of ``device_batch``
    scenarios each (the last padded by repeating the last scenario), ``(device, (x0s,
    warmup_u, keys))`` per wave (over several processes: one wave over the global mesh, its
    ``device`` ``None``), and ``n`` the real scenarios."""

    waves: list
    n: int


class BatchedClosedLoop:
    """Closed loops from many initial states as one jit-compiled, ``vmap``-ed computation.

    Call it as ``run(params, x0s: (B, n_x), warmup_u: (B, N, n_u), keys: (B,), guard=None)``
    -> [`ClosedLoopResult`][jaxmpc.closed_loop.ClosedLoopResult] with a leading ``B`` axis. ``guard`` (one [`Guard`][jaxmpc.guard.Guard]
    shared by all scenarios) and the surrogate are traced, so changing their numbers does not
    recompile; shapes (``B``, horizon, knots, ...) are static.

    The batch runs in *waves* of ``device_batch`` scenarios (default
    [`default_device_batch`][jaxmpc.closed_loop.default_device_batch] of ``B``), dealt round-robin to the JAX devices (GPUs, TPU
    cores, or CPU devices: [`use_cpu_cores`][jaxmpc.closed_loop.use_cpu_cores]), each wave its own single-device
    computation of one compiled shape, dispatched asynchronously so that the devices run side
    by side. A scenario's numbers depend on the wave shape only, never on the device count
    or on how a caller chunks the batch ([`run_in_chunks`][jaxmpc.closed_loop.run_in_chunks]): the same ``device_batch``
    gives bit-for-bit the same decisions on one device or several. (One program partitioned
    over the devices would not: XLA's partitioned program rounds differently in the last
    bits, which a searched closed loop amplifies.) Over several processes
    (``jax.distributed``) the batch is instead one program sharded over the global mesh.
    """

    def __init__(self, plant: Plant, controller: RecedingHorizon, n_steps: int,
                 cost: Callable | None = None, devices=None, device_batch: int | None = None):
        self.plant, self.controller, self.n_steps, self.cost = plant, controller, n_steps, cost
        self.devices = list(jax.devices() if devices is None else devices)
        if device_batch is not None and (isinstance(device_batch, bool)
                                         or not isinstance(device_batch, int)
                                         or device_batch < 1):
            raise ValueError(f"device_batch must be an integer >= 1; got {device_batch!r}")
        self.device_batch = device_batch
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

    def guard_or_disabled(self, guard: Guard | None) -> Guard:
        """``guard``, or the guard that overrides nothing."""
        return guard if guard is not None else Guard.disabled(self.controller.n_features,
                                                              self.controller.n_u)

    def wave_size(self, n_scenarios: int) -> int:
        return self.device_batch or default_device_batch(n_scenarios, self.devices)

    def place(self, x0s, warmup_u, keys) -> Placed:
        """Check the inputs and lay them out in waves on the devices ([`Placed`][jaxmpc.closed_loop.Placed])."""
        if np.ndim(x0s) != 2:
            raise ValueError(f"x0s must have shape (B, n_x={self.plant.n_x}); got "
                             f"{np.shape(x0s)}")
        check_loop_inputs(self.plant, self.controller, x0s, warmup_u, keys)
        n = x0s.shape[0]
        if jax.process_count() > 1:  # one program over the global mesh
            pad = (-n) % self.n_devices
            arrays = [jnp.asarray(a) for a in (x0s, warmup_u, keys)]
            if pad:
                arrays = [jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]) for a in arrays]
            sharding = jax.sharding.NamedSharding(self._mesh,
                                                  jax.sharding.PartitionSpec("scenario"))
            # No target for the parameters: jit replicates them (a device_put of a global
            # sharding would compare them across processes, and NaN != NaN).
            return Placed([(None, tuple(jax.device_put(a, sharding) for a in arrays))], n)
        size = self.wave_size(n)
        idx = np.minimum(np.arange(-(-n // size) * size), n - 1)  # pad the last wave
        arrays = [np.asarray(a)[idx] for a in (x0s, warmup_u, keys)]
        waves = []
        for j, start in enumerate(range(0, idx.size, size)):
            device = self.devices[j % self.n_devices]
            waves.append((device, tuple(jax.device_put(a[start:start + size], device)
                                        for a in arrays)))
        return Placed(waves, n)

    def dispatch(self, function, params, placed: Placed, guard) -> ClosedLoopResult:
        """Run ``function(device, params, guard, x0s, warmup_u, keys)`` on every wave of
        ``placed`` (on its device) and gather the results in scenario order."""
        guard = self.guard_or_disabled(guard)
        # Every wave is dispatched before any is read: the devices run side by side.
        results = [function(device, *_put((params, guard), device), *arrays)
                   for device, arrays in placed.waves]
        return _gathered(results, placed.n)

    def __call__(self, params, x0s, warmup_u, keys, guard=None) -> ClosedLoopResult:
        self.controller.check_params(params)
        placed = self.place(x0s, warmup_u, keys)
        return self.dispatch(lambda device, p, g, *a: self._jitted(p, *a, g), params,
                             placed, guard)

    def compile(self, params, x0s, warmup_u, keys, guard=None) -> "CompiledClosedLoop":
        """Compile ahead of time for the wave shape of this batch, once per device used;
        returns a [`CompiledClosedLoop`][jaxmpc.closed_loop.CompiledClosedLoop], called with the same arguments as the run
        itself (a batch with the same wave size), which does not recompile."""
        self.controller.check_params(params)
        placed = self.place(x0s, warmup_u, keys)
        guard = self.guard_or_disabled(guard)
        first = {}
        for device, arrays in placed.waves:
            first.setdefault(device, arrays)

        def build(device):
            p, g = _put((params, guard), device)
            return self._jitted.lower(p, *first[device], g).compile()

        # One executable per device (an executable is bound to its device); XLA compiles
        # without the GIL, so the devices' compilations run side by side.
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=len(first)) as pool:
            executables = dict(zip(first, pool.map(build, first)))
        return CompiledClosedLoop(self, executables, self.wave_size(x0s.shape[0]))


class CompiledClosedLoop:
    """A [`BatchedClosedLoop`][jaxmpc.closed_loop.BatchedClosedLoop] compiled for one wave shape (``executables``: one per
    device); ``memory_bytes`` is XLA's own account of one wave's arguments, outputs and
    temporaries (``None`` where the backend does not report it)."""

    def __init__(self, loop: BatchedClosedLoop, executables: dict, device_batch: int):
        self.loop, self.executables, self.device_batch = loop, executables, device_batch
        self.memory_bytes = _memory_bytes(next(iter(executables.values())))

    def cost_analysis(self):
        """XLA's cost analysis of one wave (``None`` where the backend gives none)."""
        try:
            analysis = next(iter(self.executables.values())).cost_analysis()
        except Exception:  # not every backend reports it
            return None
        return analysis[0] if isinstance(analysis, (list, tuple)) else analysis

    def __call__(self, params, x0s, warmup_u, keys, guard=None) -> ClosedLoopResult:
        placed = self.loop.place(x0s, warmup_u, keys)
        size = len(placed.waves[0][1][0])
        if size != self.device_batch:
            raise ValueError(f"compiled for waves of {self.device_batch} scenarios; this batch "
                             f"of {x0s.shape[0]} runs in waves of {size}")
        return self.loop.dispatch(lambda device, p, g, *a: self.executables[device](p, *a, g),
                                  params, placed, guard)


def _put(tree, device):
    """``tree`` on ``device``; as it is for a wave over the global mesh (``device`` ``None``:
    jit replicates it)."""
    return tree if device is None else jax.device_put(tree, device)


def _gathered(results: list, n: int) -> ClosedLoopResult:
    """The waves' results in order, the first ``n`` scenarios. Over several processes
    (``jax.distributed``) every process gets the whole result, gathered from all hosts
    (NumPy arrays), since a process can read only its own devices' shards."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        results = [multihost_utils.process_allgather(r, tiled=True) for r in results]
    if len(results) == 1:
        return jax.tree_util.tree_map(lambda a: a[:n], results[0])
    return jax.tree_util.tree_map(lambda *a: np.concatenate([np.asarray(v) for v in a])[:n],
                                  *results)


def run_in_chunks(run: Callable, params, x0s, warmup_u, keys, guard=None,
                  chunk_size: int | None = None, progress: bool = False) -> ClosedLoopResult:
    """Call ``run`` (a [`BatchedClosedLoop`][jaxmpc.closed_loop.BatchedClosedLoop] or its ``compile``-d form) on ``chunk_size``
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


def batched_closed_loop(plant: Plant, controller: RecedingHorizon, n_steps: int,
                        cost: Callable | None = None, devices=None,
                        device_batch: int | None = None) -> BatchedClosedLoop:
    """A jit-compiled ``run(params, x0s: (B, n_x), warmup_u: (B, N, n_u), keys: (B,),
    guard=None)`` over all scenarios, in waves of ``device_batch`` scenarios dealt to
    ``devices`` (default: all JAX devices); see [`BatchedClosedLoop`][jaxmpc.closed_loop.BatchedClosedLoop]. ``cost`` records
    the realised horizon cost."""
    return BatchedClosedLoop(plant, controller, n_steps, cost, devices, device_batch)


def use_cpu_cores(n_devices: int | None = None) -> int:
    """Split the CPU into ``n_devices`` JAX devices (default: one per core this process may
    use), so that [`BatchedClosedLoop`][jaxmpc.closed_loop.BatchedClosedLoop] shards its scenarios over every core.

    XLA runs one small closed-loop step (a few hundred rows of MLP evaluations) on one thread;
    with one device per core the waves of a batch run side by side. The decisions are those
    of one device, bit for bit ([`BatchedClosedLoop`][jaxmpc.closed_loop.BatchedClosedLoop]: the wave shape does not depend on
    the device count). Must be called before the first JAX computation of the process
    (``jaxmpc run`` does);
    afterwards it changes nothing and returns the device count already in use. Returns the
    number of CPU devices.

    Raises:
        ValueError: ``n_devices < 1``.
    """
    if n_devices is None:
        n_devices = cores()
    if isinstance(n_devices, bool) or not isinstance(n_devices, int) or n_devices < 1:
        raise ValueError(f"n_devices must be an integer >= 1; got {n_devices!r}")
    try:
        jax.config.update("jax_num_cpu_devices", n_devices)
    except RuntimeError:  # the backend has started: its devices are fixed
        return len(jax.devices("cpu"))
    return n_devices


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
