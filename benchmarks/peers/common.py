"""What the peers' benchmarks share: the validation run's seeds, the NARX model they time,
how a search's evaluations are counted and budgeted, and the chosen DeePC weights of the
side-by-side artifacts (``benchmarks/peers/cstr.json``, ``chemostat.json``).

The methods themselves are the library's (:mod:`jaxmpc.methods`); the side by side is a
``jaxmpc study`` whose variants are methods (``studies/peers_cstr_methods.toml``).
"""

from __future__ import annotations

import dataclasses
import subprocess
from pathlib import Path

import jax
import jax.numpy as jnp

from jaxmpc.learned_dynamics import NarxSettings
from jaxmpc.optimisers import Search
from jaxmpc.pipeline import prepare
from jaxmpc.study import seeded_config

ROOT = Path(__file__).resolve().parents[2]

#: The validation run that tunes each peer: a data seed and initial states nobody evaluates.
VALIDATION_SEED = 1000
VALIDATION_STATE_SEED = 77
VALIDATION_STATES = 4

#: The learned-dynamics model the artifacts measured: four members of 32 x 32.
NARX = NarxSettings(mlp=dataclasses.replace(NarxSettings().mlp, widths=(32, 32)))


def peer_setup(config, data_seed: int, n_samples: int, validation: bool = False):
    """The study's run of ``config`` on ``data_seed`` with ``n_samples`` of excitation and no
    iterative rounds (and, for validation, other initial states)."""
    changes = {"excitation.n_samples": n_samples, "iterate.rounds": 0}
    if validation:
        changes |= {"study.spec_states": False, "study.n_random_states": VALIDATION_STATES,
                    "study.state_seed": VALIDATION_STATE_SEED}
    return prepare(seeded_config(config.with_values(changes), data_seed))


def n_steps_of(setup) -> int:
    """The closed loop's samples in all, its warm-up included."""
    return int(round(setup.config.closed_loop.t_final / setup.plant.tau))


def evaluations_per_decision(search: Search, n_params: int) -> int:
    """The cost evaluations ``search`` spends on one decision over ``n_params`` plan values,
    as the search itself counts them (``SearchResult.n_evals``, value and gradient counted as
    one), run once on a quadratic in the unit box."""
    lo, hi = jnp.zeros(n_params), jnp.ones(n_params)
    result = search(lambda x, _: jnp.sum((x - 0.3) ** 2), jax.random.key(0),
                    jnp.full(n_params, 0.5), None, lo, hi)
    return int(result.n_evals)


def mppi_search(our_search: Search, our_evals: int, multiple: int) -> Search:
    """MPPI with ``multiple`` times ``our_evals`` evaluations a decision over ours' number of
    starts: per start ``1 + iterations x samples``, samples ``8 x multiple``."""
    n_starts = our_search.n_starts
    per_start = multiple * our_evals // n_starts - 1
    n_samples = 8 * multiple
    return Search("mppi", n_starts=n_starts, n_iterations=max(1, per_start // n_samples),
                  n_samples=n_samples)


def grid_key(lambda_g: float, lambda_y: float) -> str:
    return f"{lambda_g:g},{lambda_y:g}"


def chosen_lambdas(entry: dict) -> tuple[float, float]:
    """DeePC's ``(lambda_g, lambda_y)`` chosen on a budget's validation grid (``entry``: one
    budget of the artifact): the inverse of :func:`grid_key`."""
    lambda_g, lambda_y = map(float, entry["validation"]["deepc"]["chosen"].split(","))
    return lambda_g, lambda_y


def checkout_commit() -> str:
    return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          cwd=ROOT).stdout.strip()
