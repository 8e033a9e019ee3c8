"""One process of the 2-process ``jax.distributed`` test (tests/test_distributed.py): the
scenario-sharded closed loop over a global mesh of both processes' CPU devices.

    python tests/distributed_worker.py PROCESS_ID PORT OUT.npz
"""

import sys

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_cpu_collectives_implementation", "gloo")


def problem():
    """A small forest controller on the CSTR, the same in every process (seeded)."""
    import jax.numpy as jnp

    from jaxmpc import batched_closed_loop, economic_cost, make_controller, simulate
    from jaxmpc.excitation import random_piecewise_constant
    from jaxmpc.learning_set import build_learning_set
    from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax
    from jaxmpc.plants import bailey_cstr
    from helpers import flat_settings

    plant = bailey_cstr("tsit5")
    u = random_piecewise_constant(jax.random.PRNGKey(0), 2000, plant.u_lo, plant.u_hi, 1, 20)
    _, y, _ = jax.jit(lambda x, u: simulate(plant, x, u))(jnp.array([0.1, 0.1, 0.15]), u)
    data = build_learning_set(y, u, 20, economic_cost(0.0))
    params = forest_to_jax(fit_forest(np.asarray(data.features), np.asarray(data.labels),
                                      n_estimators=4, max_leaf_nodes=100, seed=0))
    controller = make_controller(flat_settings(horizon=20, knots=(0, 4), n_iterations=6),
                                 forest_predict, plant.u_lo, plant.u_hi, 1)
    x0s = jnp.array([[0.05, 0.05, 0.1], [0.5, 0.0, 0.3], [0.2, 0.1, 0.1], [0.1, 0.2, 0.15]])
    warmup = jnp.full((4, 20, 1), 0.2)
    keys = jax.random.split(jax.random.PRNGKey(1), 4)
    loop = batched_closed_loop(plant, controller, 60)
    return loop, params, x0s, warmup, keys


if __name__ == "__main__":
    process_id, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    jax.distributed.initialize(f"localhost:{port}", num_processes=2, process_id=process_id)
    assert jax.process_count() == 2 and len(jax.devices()) == 2
    loop, params, x0s, warmup, keys = problem()
    assert loop.n_devices == 2  # the global mesh spans both processes
    result = loop(params, x0s, warmup, keys)
    if process_id == 0:
        np.savez(out, **{k: np.asarray(v) for k, v in result._asdict().items()})
    jax.distributed.shutdown()
