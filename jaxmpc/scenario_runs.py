"""The batched closed loop over a prepared setup's scenarios: [`build_scenarios`][jaxmpc.scenario_runs.build_scenarios] turns
``[closed_loop]`` ([`ClosedLoopConfig`][jaxmpc.scenarios.ClosedLoopConfig]) into the arrays the batched
loop takes, [`run_closed_loop`][jaxmpc.scenario_runs.run_closed_loop] compiles it once per shape and runs it in waves, and
[`window_values`][jaxmpc.scenario_runs.window_values] scores a run's records by the setup's cost.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc.closed_loop import (
    ClosedLoopResult,
    batched_closed_loop,
    chunk_of_waves,
    default_device_batch,
    run_in_chunks,
)
from jaxmpc.diagnostics import window_key
from jaxmpc.excitation import random_piecewise_constant
from jaxmpc.guard import Guard
from jaxmpc.pipeline_steps import Setup
from jaxmpc.plant import check_rk4_stability
from jaxmpc.scenarios import ClosedLoopConfig, Scenarios

def build_scenarios(setup: Setup, scenarios: ClosedLoopConfig | None = None) -> Scenarios:
    """Initial states ``(B, n_x)``, warm-up inputs ``(B, N, n_u)`` and search keys ``(B,)``:
    every initial state once per seed (one seed: the states in order)."""
    config, plant = setup.config, setup.plant
    scenarios = scenarios or config.closed_loop
    states = scenarios.scenario_states(setup.spec)
    ex, n, horizon = config.excitation, states.shape[0], config.features.horizon
    draw = jax.jit(jax.vmap(lambda k: random_piecewise_constant(
        k, horizon, plant.u_lo, plant.u_hi, ex.min_duration, ex.max_duration)))
    x0s, warmups, search, seeds = [], [], [], []
    for seed in scenarios.scenario_seeds():
        keys = jax.random.split(jax.random.PRNGKey(seed), 2 * n)
        x0s.append(states)
        warmups.append(draw(keys[:n]))
        search.append(keys[n:])
        seeds.append(np.full(n, seed))
    return Scenarios(jnp.asarray(np.concatenate(x0s)), jnp.concatenate(warmups),
                     jnp.concatenate(search), np.concatenate(seeds))


#: Compiled closed loops of this process, newest last: the check runs of every round of
#: iterative learning are the same computation on other parameter values (a refit changes the
#: numbers, not the shapes), so one compilation serves them all. The key holds the objects
#: themselves (compared by identity) and the shapes of every argument.
_COMPILED: list = []
_COMPILED_KEEP = 8


def _shapes(tree) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return (treedef, tuple((np.shape(a), str(np.asarray(a).dtype) if not hasattr(a, "dtype")
                            else str(a.dtype)) for a in leaves))


def compiled_loops() -> int:
    """How many compiled closed loops this process keeps (at most 8, newest last)."""
    return len(_COMPILED)


def clear_compiled_loops() -> None:
    """Forget every compiled closed loop: the next run compiles afresh."""
    _COMPILED.clear()


def _compiled_loop(setup: Setup, controller, params, n_steps: int, wave: int,
                   inputs, guard):
    """The compiled batched closed loop for these objects and shapes, compiled once."""
    objects = (setup.plant, controller, setup.cost)
    shapes = (n_steps, wave, _shapes(params), _shapes(inputs), _shapes(guard),
              tuple(jax.devices()))
    for cached_objects, cached_shapes, compiled in _COMPILED:
        if all(a is b for a, b in zip(cached_objects, objects)) and cached_shapes == shapes:
            return compiled
    run = batched_closed_loop(setup.plant, controller, n_steps, cost=setup.cost,
                              device_batch=wave)
    compiled = run.compile(params, *inputs, guard)
    _COMPILED.append((objects, shapes, compiled))
    del _COMPILED[:-_COMPILED_KEEP]
    return compiled


def run_closed_loop(setup: Setup, controller, params, guard: Guard | None = None,
                    progress: bool = False, scenarios: Scenarios | None = None,
                    scenario_config: ClosedLoopConfig | None = None):
    """Compile and run the batched closed loop over all scenarios, in waves of
    ``device_batch`` scenarios (default: [`default_device_batch`][jaxmpc.closed_loop.default_device_batch] of
    all of them) dealt to the JAX devices, ``chunk_size`` at a time if set (rounded up to
    one wave per device: [`chunk_of_waves`][jaxmpc.closed_loop.chunk_of_waves]); returns ``(result, compile_s, run_s)`` with NumPy arrays. A scenario's
    numbers depend on the wave size only: not on the device count, nor on the chunks."""
    scenario_config = scenario_config or setup.config.closed_loop
    n_steps = int(round(scenario_config.t_final / setup.plant.tau))
    if scenarios is None:
        scenarios = build_scenarios(setup, scenario_config)
    x0s, warmup, keys = scenarios.x0s, scenarios.warmup, scenarios.keys
    check_rk4_stability(setup.plant, x0s)  # warns only for the paper's RK4 discretisation
    n = x0s.shape[0]
    if getattr(controller, "host", False):  # a host-side method (DeePC): no jit, no waves
        from jaxmpc.deepc import host_closed_loop

        start = time.perf_counter()
        result = host_closed_loop(setup.plant, params, x0s, warmup, n_steps, setup.cost)
        return result, 0.0, time.perf_counter() - start
    # The check and collection runs of [iterate] take [closed_loop]'s device_batch too.
    wave = (scenario_config.device_batch or setup.config.closed_loop.device_batch
            or default_device_batch(n))
    chunk = chunk_of_waves(scenario_config.chunk_size, n, wave, len(jax.local_devices()))
    start = time.perf_counter()
    compiled = _compiled_loop(setup, controller, params, n_steps, wave,
                              (x0s[:chunk], warmup[:chunk], keys[:chunk]), guard)
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    result = run_in_chunks(compiled, params, x0s, warmup, keys, guard, chunk, progress)
    return result, compile_s, time.perf_counter() - start


def window_values(result: ClosedLoopResult, setup: Setup, windows) -> list[dict]:
    """Per scenario, the economic value ``-cost(y, u)`` of each window's whole record
    (``{"value_<a>_<b>": float}``): the plant-independent score of a window, for any cost
    (for a mean-type cost, the mean rate over the window; a terminal term of the cost then
    weighs the window's last sample)."""
    tau, out = setup.plant.tau, [dict() for _ in range(result.y.shape[0])]
    times = np.arange(result.y.shape[1]) * tau
    score = jax.jit(jax.vmap(lambda y, u: -setup.cost(y, u)))
    for a, b in windows:
        mask = (times >= a - 1e-9) & (times < b - 1e-9)
        values = np.asarray(score(jnp.asarray(result.y[:, mask]), jnp.asarray(result.u[:, mask])))
        for row, value in zip(out, values):
            row[window_key("value", (a, b))] = float(value)
    return out
