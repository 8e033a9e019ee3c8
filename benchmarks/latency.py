"""One MPC decision's latency in a process pinned to a set of CPU cores.

    python -m benchmarks.latency --cores 0 --inputs INPUTS.npz --repeats 50 A=ctrl_a.npz ...

Each ``NAME=FILE`` is a controller saved by :func:`jaxmpc.persistence.save_controller`; the
decision is timed on the window ``y_past``, ``u_past`` stored in ``INPUTS.npz`` (median of
``--repeats`` calls after one). Prints one JSON object
``{NAME: {"ms": median milliseconds, "u": the decision's input}}``.

Why a separate process: XLA's CPU thread pool is sized from the process's CPU affinity when
the backend starts, so the pinning must come before the first computation. One decision is a
small computation (a few thousand tree-node visits per Torczon iteration); spread over two
threads, the hand-offs between them cost more than the work, and the timing becomes bimodal
with the other core's load. Pinned to one core, as a real-time controller process would be,
it runs on one thread.
"""

from __future__ import annotations

import argparse
import json
import os


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cores", default="0", help="comma-separated CPU cores, e.g. 0 or 0,1")
    parser.add_argument("--inputs", required=True,
                        help=".npz with y_past (N, n_y), u_past (N, n_u)")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("controllers", nargs="+", help="NAME=FILE pairs")
    args = parser.parse_args(argv)
    cores = {int(c) for c in args.cores.split(",")}
    if not hasattr(os, "sched_setaffinity"):
        parser.error("pinning to cores needs Linux (os.sched_setaffinity)")
    os.sched_setaffinity(0, cores)  # before JAX starts its backend (first computation)

    import jax
    import numpy as np

    from benchmarks.suite import median_time
    from jaxmpc.experiment import enable_x64
    from jaxmpc.persistence import load_controller

    enable_x64()
    with np.load(args.inputs) as data:
        y_past, u_past = jax.numpy.asarray(data["y_past"]), jax.numpy.asarray(data["u_past"])
    out = {}
    for pair in args.controllers:
        name, path = pair.split("=", 1)
        controller, params = load_controller(path)
        decide = jax.jit(controller.decide)
        call = (params, y_past, u_past, controller.initial_guess(), jax.random.PRNGKey(0))
        decision = decide(*call)
        out[name] = {"ms": 1e3 * median_time(lambda: decide(*call), args.repeats),
                     "u": np.asarray(decision.u).tolist()}
    print(json.dumps(out), flush=True)
    return out


if __name__ == "__main__":
    main()
