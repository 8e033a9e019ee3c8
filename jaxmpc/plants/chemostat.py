"""A continuous bioreactor (chemostat) with Monod growth: the second example plant.

    X' = (mu(S) - D) X                    biomass
    S' = D (S_f - S) - mu(S) X / Y        substrate,   mu(S) = mu_max S / (K_s + S)

Inputs: the dilution rate ``D`` (and, in the two-input variant, the feed concentration
``S_f``). Outputs: the biomass ``X`` (and the substrate ``S`` in the two-input variant).
Its economic objective is the biomass productivity ``D X``: washing the culture out faster
produces more until the growth can no longer keep up (at ``D`` close to ``mu(S_f)``), so the
best steady dilution rate sits close to a cliff. Nothing in the library knows this plant: it
is built with :func:`jaxmpc.plant.vector_field_plant` like any user plant.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from jaxmpc.plant import Plant, PlantSpec, vector_field_plant

CHEMOSTAT_MU_MAX = 1.0
CHEMOSTAT_KS = 0.5
CHEMOSTAT_YIELD = 0.5
CHEMOSTAT_FEED = 10.0
CHEMOSTAT_TAU = 0.1
#: Dilution-rate box of the one-input variant (washout starts near D = 0.95).
CHEMOSTAT_D_BOX = (0.05, 0.9)
#: Feed-concentration box of the two-input variant.
CHEMOSTAT_FEED_BOX = (5.0, 15.0)

#: Initial states (X, S) of the example study: lean, rich, nearly washed out, ...
CHEMOSTAT_INITIAL_STATES = (
    (0.5, 9.0),
    (4.5, 0.5),
    (2.0, 5.0),
    (0.2, 1.0),
    (3.0, 3.0),
    (1.0, 0.2),
)


def monod_growth(s):
    """Specific growth rate ``mu(S)``."""
    return CHEMOSTAT_MU_MAX * s / (CHEMOSTAT_KS + s)


def chemostat_vector_field(x, u):
    """``dx/dt`` for ``x = (X, S)`` and ``u = (D,)`` or ``u = (D, S_f)``."""
    biomass, substrate = x[0], jnp.maximum(x[1], 0.0)
    dilution = u[0]
    feed = u[1] if u.shape[0] > 1 else CHEMOSTAT_FEED
    growth = monod_growth(substrate) * biomass
    return jnp.stack([growth - dilution * biomass,
                      dilution * (feed - substrate) - growth / CHEMOSTAT_YIELD])


def chemostat(feed_input: bool = False, integrator: str = "tsit5", rtol: float = 1e-7,
              atol: float = 1e-9) -> Plant:
    """The chemostat as a :class:`~jaxmpc.plant.Plant`, sampled every 0.1 time units.

    Args:
        feed_input: ``False``: one input ``D``, one output ``X``. ``True``: inputs
            ``(D, S_f)``, outputs ``(X, S)`` (the MIMO example).
        integrator: the plant is not stiff, so the explicit adaptive Tsit5 is the default.
    """
    if feed_input:
        lo = (CHEMOSTAT_D_BOX[0], CHEMOSTAT_FEED_BOX[0])
        hi = (CHEMOSTAT_D_BOX[1], CHEMOSTAT_FEED_BOX[1])
        output, n_y = (lambda x: x), 2
    else:
        lo, hi = CHEMOSTAT_D_BOX
        output, n_y = (lambda x: x[:1]), 1
    return vector_field_plant(chemostat_vector_field, output, lo, hi, CHEMOSTAT_TAU, n_x=2,
                              n_y=n_y, integrator=integrator, rtol=rtol, atol=atol,
                              name="chemostat_mimo" if feed_input else "chemostat")


#: Where the learning record starts, and the box of random initial states.
CHEMOSTAT_EXCITATION_X0 = (2.0, 5.0)
CHEMOSTAT_STATE_LO = (0.2, 0.2)
CHEMOSTAT_STATE_HI = (5.0, 9.0)
#: The example study's report window (after the start-up transient).
CHEMOSTAT_WINDOWS = ((15.0, 40.0),)


def chemostat_spec(feed_input: bool = False, integrator: str = "tsit5", rtol: float = 1e-7,
                   atol: float = 1e-9) -> PlantSpec:
    """The chemostat with its experiment defaults (``[plant] name = "chemostat"``; the
    arguments are :func:`chemostat`'s). No reference value: its best constant input depends
    on the cost, which ``examples/chemostat.py`` finds by a grid search."""
    return PlantSpec(chemostat(feed_input, integrator, rtol, atol),
                     initial_states=CHEMOSTAT_INITIAL_STATES,
                     excitation_x0=CHEMOSTAT_EXCITATION_X0, state_lo=CHEMOSTAT_STATE_LO,
                     state_hi=CHEMOSTAT_STATE_HI, windows=CHEMOSTAT_WINDOWS)


def productivity_cost():
    """The one-input chemostat's economic cost, ``-mean(D X)`` over the horizon (lower is
    better): ``[cost] factory = "jaxmpc.plants.chemostat:productivity_cost"``."""
    def cost(y_future, u_future):
        return -jnp.mean(u_future[:, 0] * y_future[:, 0])
    return cost


def profit_cost(feed_price: float = 0.1):
    """The two-input chemostat's economic cost, ``-mean(D (X - feed_price S_f))`` over the
    horizon (biomass sold, substrate bought; lower is better): ``[cost] factory =
    "jaxmpc.plants.chemostat:profit_cost"`` with ``[plant.options] feed_input = true``."""
    if not math.isfinite(feed_price):
        raise ValueError(f"feed_price must be finite; got {feed_price!r}")

    def cost(y_future, u_future):
        return -jnp.mean(u_future[:, 0] * (y_future[:, 0] - feed_price * u_future[:, 1]))
    return cost
