"""One MPC decision's latency as users run it: in-process, isolated, and pinned by hand.

    python -m benchmarks.latency [--decisions 1000] [--out benchmarks/latency.json] [--quick]

Setting A (``configs/paper_dof2.toml``: the 100-tree forest, knots {0, 10}, 1 x 30 Torczon),
one :class:`~jaxmpc.live.LiveController` call per decision on windows of the learning record
(a new window every call, the controller's own warm start and key stream), three ways:

* ``in-process``: ``LiveController(...)`` in this process, unpinned (what a user gets by
  default: XLA spreads each decision over its thread pool);
* ``isolated``: ``LiveController(..., isolate=True)`` from this same unpinned process: the
  decisions run in a worker process that pins itself to one core before its JAX starts
  (the round trip through the pipe is included);
* ``pinned by hand``: a subprocess pinned to one core before JAX starts (``taskset`` /
  ``os.sched_setaffinity``), running the in-process controller;
* ``isolated`` and ``pinned by hand``, ``--pace-ms`` apart (default 10 ms): one call per
  sample period, as a plant's loop makes them. The period is longer than the worker's 2 ms
  busy-poll (``LiveController(spin_s=...)``), so the isolated call also pays the sleeping
  worker's wake-up; both pay what an idle pause costs a core (caches, clock).

The modes alternate in rounds (``--rounds``) so that the machine's load falls on all of them;
p50 / p95 / p99 over all decisions of a mode, with the load average at the start and the end.

    python -m benchmarks.latency --worker --cores 0 --inputs INPUTS.npz --repeats 50 NAME=FILE

is the pinned helper (also used by ``python -m benchmarks``): it prints one JSON object
``{NAME: {"ms": median ms, "u": the decision's input}}`` for one fixed window.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _percentiles(times_s) -> dict:
    import numpy as np

    ms = 1e3 * np.asarray(times_s)
    return {"p50_ms": float(np.percentile(ms, 50)), "p95_ms": float(np.percentile(ms, 95)),
            "p99_ms": float(np.percentile(ms, 99)), "n": int(ms.size)}


def time_calls(live, windows, warmup: int = 20, gap_s: float = 0.0) -> list[float]:
    """Wall time of ``live(y_past, u_past)`` on each window, after ``warmup`` calls; with
    ``gap_s``, the caller sleeps that long (untimed) before each call."""
    for y_past, u_past in windows[:warmup]:
        live(y_past, u_past)
    times = []
    for y_past, u_past in windows:
        if gap_s:
            time.sleep(gap_s)
        start = time.perf_counter()
        live(y_past, u_past)
        times.append(time.perf_counter() - start)
    return times


def pinned_round(path: str, inputs: str, core: int, gap_ms: float = 0.0) -> list[float]:
    """A subprocess pinned to ``core`` times the in-process controller on the windows
    (``gap_ms`` apart)."""
    command = [sys.executable, "-m", "benchmarks.latency", "--worker-windows", "--cores",
               str(core), "--inputs", inputs, "--gap-ms", str(gap_ms), f"A={path}"]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"pinned latency run failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])["A"]["times_s"]


def run_table(args) -> dict:
    import jax
    import numpy as np

    from benchmarks.bench import fitted_setting_a, machine_description
    from jaxmpc.pipeline import enable_x64
    from jaxmpc.live import LiveController
    from jaxmpc.persistence import save_controller, write_text_atomic

    enable_x64()
    load_start = os.getloadavg()
    per_round = args.decisions // args.rounds
    trained, windows = fitted_setting_a(args.quick, n_windows=per_round)
    config = trained.setup.config
    controller, fitted = trained.controller, trained.fitted
    core = sorted(os.sched_getaffinity(0))[-1]
    paced, pinned_paced = (f"{mode}, {args.pace_ms:g} ms apart"
                           for mode in ("isolated", "pinned by hand"))
    times = {"in-process": [], "isolated": [], "pinned by hand": [], paced: [],
             pinned_paced: []}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "controller.npz")
        save_controller(path, controller, fitted.params)
        inputs = os.path.join(tmp, "windows.npz")
        np.savez(inputs, y=np.stack([w[0] for w in windows]), u=np.stack([w[1] for w in windows]))
        here = LiveController(controller, fitted.params, jax.random.PRNGKey(0))
        away = LiveController(controller, fitted.params, jax.random.PRNGKey(0), isolate=True,
                              core=core)
        try:
            for _ in range(args.rounds):
                times["in-process"] += time_calls(here, windows)
                times["isolated"] += time_calls(away, windows)
                times["pinned by hand"] += pinned_round(path, inputs, core)
                times[paced] += time_calls(away, windows, gap_s=args.pace_ms / 1e3)
                times[pinned_paced] += pinned_round(path, inputs, core, args.pace_ms)
        finally:
            away.close()
    worker = "the library's worker, to one core"
    by_hand = "the whole process, by hand"
    pinning = {"in-process": "nothing", "isolated": worker, "pinned by hand": by_hand,
               paced: worker, pinned_paced: by_hand}
    rows = [{"mode": mode, "pinned": pinning[mode], **_percentiles(values)}
            for mode, values in times.items()]
    out = {
        "command": "python -m benchmarks.latency" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%d"),
        "machine": machine_description(),
        "setting": (f"A ({config.name}: {config.surrogate.settings.n_estimators}-tree forest, "
                    f"knots {{0, 10}}, 1 x 30 Torczon)"),
        "evals_per_decision": here.last["n_evals"],
        "rounds": args.rounds, "decisions_per_mode": per_round * args.rounds,
        "worker_core": core, "worker_spin_s": away.spin_s, "pace_ms": args.pace_ms,
        "load_average": {"start": list(load_start), "end": list(os.getloadavg())},
        "rows": rows,
    }
    write_text_atomic(args.out, json.dumps(out, indent=1))
    for row in rows:
        print(f"{row['mode']}: p50 {row['p50_ms']:.3f} ms, p95 {row['p95_ms']:.3f}, "
              f"p99 {row['p99_ms']:.3f}")
    return out


def run_worker(args) -> dict:
    """The pinned helper: pin first, then start JAX (module docstring)."""
    cores = {int(c) for c in args.cores.split(",")}
    if not hasattr(os, "sched_setaffinity"):
        raise SystemExit("pinning to cores needs Linux (os.sched_setaffinity)")
    os.sched_setaffinity(0, cores)  # before JAX starts its backend (first computation)

    import jax
    import numpy as np

    from jaxmpc.pipeline import enable_x64
    from jaxmpc.live import LiveController
    from jaxmpc.persistence import load_controller

    enable_x64()
    out = {}
    with np.load(args.inputs) as data:
        arrays = {k: data[k] for k in data.files}
    for pair in args.controllers:
        name, path = pair.split("=", 1)
        controller, params = load_controller(path)
        if args.worker_windows:  # one call per stored window, as the table's other modes
            live = LiveController(controller, params, jax.random.PRNGKey(0))
            windows = list(zip(arrays["y"], arrays["u"]))
            out[name] = {"times_s": time_calls(live, windows, gap_s=args.gap_ms / 1e3)}
            continue
        from benchmarks.bench import median_time

        y_past, u_past = jax.numpy.asarray(arrays["y_past"]), jax.numpy.asarray(arrays["u_past"])
        decide = jax.jit(controller.decide)
        call = (params, y_past, u_past, controller.initial_guess(), jax.random.PRNGKey(0))
        decision = decide(*call)
        out[name] = {"ms": 1e3 * median_time(lambda: decide(*call), args.repeats),
                     "u": np.asarray(decision.u).tolist()}
    print(json.dumps(out), flush=True)
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=1000, help="per mode")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--pace-ms", type=float, default=10.0,
                        help="the paced mode's time between calls")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "latency.json")
    parser.add_argument("--quick", action="store_true", help="a small forest: a smoke test")
    parser.add_argument("--worker", action="store_true", help="the pinned helper")
    parser.add_argument("--worker-windows", action="store_true",
                        help="the pinned helper, one call per window of --inputs")
    parser.add_argument("--gap-ms", type=float, default=0.0,
                        help="the helper's time between calls")
    parser.add_argument("--cores", default="0", help="the helper's cores, e.g. 0 or 0,1")
    parser.add_argument("--inputs", help="the helper's .npz: y_past, u_past (or y, u windows)")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("controllers", nargs="*", help="the helper's NAME=FILE pairs")
    args = parser.parse_args(argv)
    if args.worker or args.worker_windows:
        return run_worker(args)
    return run_table(args)


if __name__ == "__main__":
    main()
