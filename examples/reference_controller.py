"""The perfect-model yardstick on the CSTR: how much production the receding-horizon problem
itself allows, before any learning.

The same horizon (``N = 100``), the same box and the same cost as the data-driven controller,
solved on the true plant model (gradients through the plant solve) from the 9 reference
initial states, in one batched run per setting of the one closed loop (the model method of
:mod:`jaxmpc.methods`: the loop hands it the state), after the same warm-up of ``N``
samples at the box centre as every method's scenarios:

* ``knots``: the paper's two knots ``{0, 10}``, ``alpha = 0``, a thorough multi-start search;
* ``free``: all ``N`` inputs free, terminal weight ``alpha = 0.3``, the shifted previous plan
  and a cold restart from the box centre at every decision.

Writes ``reference.md`` / ``reference.json`` (mean y over [2,10] and [6,10] per state, as a
fraction of the steady and of the periodic optimum) and ``reference.png``.

    python examples/reference_controller.py [--out runs/reference] [--t-final 10]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc.atomic import save_figure, write_text_atomic
from jaxmpc.costs import economic_cost
from jaxmpc.diagnostics import window_means
from jaxmpc.optimisers import Search
from jaxmpc.parameterisation import InputProfile
from jaxmpc.closed_loop import batched_closed_loop
from jaxmpc.model_controller import ModelControllerSettings, make_model_controller
from jaxmpc.plants import (
    CSTR_INITIAL_STATES,
    CSTR_Y_PERIODIC_OPT,
    CSTR_Y_STEADY_OPT,
    bailey_cstr,
)

#: name -> (settings, terminal weight alpha)
SETTINGS = {
    "knots": (ModelControllerSettings(InputProfile(100, (0, 10)),
                                      Search("gradient", n_starts=4, gradient_steps=30,
                                             gradient_learning_rate=0.05)), 0.0),
    # Warm start plus a cold restart from the box centre at every decision.
    # 100 steps at 0.1: 40 steps at 0.05 stop short of the bang-bang optimum of a decision.
    "free": (ModelControllerSettings(InputProfile(100, tuple(range(100))),
                                     Search("gradient", n_starts=2, gradient_steps=100,
                                            gradient_learning_rate=0.1), cold_start=True), 0.3),
}


def run(names, out_dir, t_final: float = 10.0, settings: dict | None = None,
        initial_states=CSTR_INITIAL_STATES, progress: bool = True, windows=None) -> dict:
    """Run each named setting's reference closed loop from ``initial_states: (B, 3)``;
    returns ``{name: summary}`` with the mean y per state over ``windows`` (default: [2,10],
    [6,10], and [10,20] for runs of 20 time units or more)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    jax.config.update("jax_enable_x64", True)
    settings = SETTINGS if settings is None else settings
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plant = bailey_cstr()  # the plant in the loop
    # The controller's model: RK4 with 8 steps per sample (within 3e-4 of the adaptive solve
    # on x2), about 10x cheaper to differentiate than a diffrax solve.
    model = bailey_cstr("rk4", fixed_steps=8)
    x0s = jnp.asarray(initial_states, float)
    n_steps = int(round(t_final / plant.tau))
    if windows is None:
        windows = [(2.0, min(10.0, t_final)), (6.0, min(10.0, t_final))]
        if t_final >= 20:
            windows.append((10.0, 20.0))
    summaries = {}
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 3 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        s, alpha = settings[name]
        controller = make_model_controller(s, model, economic_cost(alpha))
        loop = batched_closed_loop(plant, controller, n_steps)
        keys = jax.random.split(jax.random.PRNGKey(0), x0s.shape[0])
        centre = 0.5 * (plant.u_lo + plant.u_hi)
        warmup = jnp.broadcast_to(jnp.asarray(centre, float),
                                  (x0s.shape[0], controller.horizon, plant.n_u))
        start = time.perf_counter()
        result = jax.block_until_ready(loop(None, x0s, warmup, keys))
        ys, us, status = result.y, result.u, result.plant_status
        seconds = time.perf_counter() - start
        rows = window_means(np.asarray(ys), plant.tau, windows)
        averages = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        summaries[name] = {
            "settings": {"knots": list(s.profile.knots) if name != "free" else "all",
                         "n_starts": s.search.n_starts,
                         "gradient_steps": s.search.gradient_steps,
                         "alpha": alpha},
            "initial_states": np.asarray(x0s).tolist(),
            "windows": [list(map(float, w)) for w in windows],
            "per_state": rows, "average": averages,
            "fraction_of_steady": {k: v / CSTR_Y_STEADY_OPT for k, v in averages.items()},
            "fraction_of_periodic": {k: v / CSTR_Y_PERIODIC_OPT for k, v in averages.items()},
            "plant_status": np.asarray(status).tolist(),
            "run_s_including_compile": seconds,
        }
        if progress:
            print(f"[{name}] mean y {averages} ({seconds:.0f} s)", flush=True)
        t = np.arange(n_steps) * plant.tau
        ax.plot(t, np.asarray(ys)[:, :, 0].T, lw=0.8)
        ax.axhline(CSTR_Y_STEADY_OPT, color="k", ls="--", lw=1, label="steady optimum")
        ax.axhline(CSTR_Y_PERIODIC_OPT, color="r", ls=":", lw=1, label="periodic optimum")
        ax.set_title(f"perfect-model reference, {name}: knots "
                     f"{summaries[name]['settings']['knots']}, alpha {alpha}", fontsize=9)
        ax.set_ylabel("y = x2")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time")
    fig.tight_layout()
    save_figure(fig, out / "reference.png", dpi=110)
    plt.close(fig)
    write_text_atomic(out / "reference.json", json.dumps(summaries, indent=2))
    keys = list(next(iter(summaries.values()))["average"])
    lines = ["| setting | " + " | ".join(f"{k}: y (of steady / of periodic)" for k in keys)
             + " |", "|---" * (len(keys) + 1) + "|"]
    for name, sm in summaries.items():
        lines.append(f"| {name} | " + " | ".join(
            f"{sm['average'][k]:.4f} ({sm['fraction_of_steady'][k]:.3f} / "
            f"{sm['fraction_of_periodic'][k]:.3f})" for k in keys) + " |")
    write_text_atomic(out / "reference.md", "\n".join(lines) + "\n")
    return summaries


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/reference")
    parser.add_argument("--t-final", type=float, default=10.0)
    parser.add_argument("--settings", nargs="*", default=list(SETTINGS), choices=list(SETTINGS))
    args = parser.parse_args(argv)
    run(args.settings, args.out, args.t_final)


if __name__ == "__main__":
    main()
