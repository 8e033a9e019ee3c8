"""A continuous bioreactor (chemostat) with Monod growth: the second example plant.

    X' = (mu(S) - D) X                    biomass
    S' = D (S_f - S) - mu(S) X / Y        substrate,   mu(S) = mu_max S / (K_s + S)

Inputs: the dilution rate ``D`` (and, in the two-input variant, the feed concentration
``S_f``). Outputs: the biomass ``X`` (and the substrate ``S`` in the two-input variant).
Its economic objective is the biomass productivity ``D X``: washing the culture out faster
produces more until the growth can no longer keep up (at ``D`` close to ``mu(S_f)``), so the
best steady dilution rate sits close to a cliff. Nothing in the library knows this plant: it
is built with [`jaxmpc.plant.vector_field_plant`][jaxmpc.plant.vector_field_plant] like any user plant.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from jaxmpc._lazy import jnp
from jaxmpc._checks import (
    POSITIVE,
    check_settings,
    described,
    finite_positive,
    positive_int,
    setting,
)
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


def _dilution_bound(value, name, settings) -> None:
    finite_positive(value, name)
    if name == "d_hi" and not settings.d_lo < value:
        raise ValueError(f"d_lo must be < d_hi; got d_lo={settings.d_lo!r}, d_hi={value!r}")


@dataclasses.dataclass(frozen=True)
class ChemostatParameters:
    """One chemostat: its Monod kinetics, feed and dilution-rate box (the defaults are the
    built-in plant's).

    Attributes:
        mu_max: the largest specific growth rate (1/time).
        k_s: the half-saturation constant.
        yield_: biomass formed per substrate consumed.
        feed: the feed's substrate concentration ``S_f``.
        d_lo: the dilution-rate box's lower bound.
        d_hi: the dilution-rate box's upper bound.
    """

    mu_max: float = setting(CHEMOSTAT_MU_MAX, POSITIVE)
    k_s: float = setting(CHEMOSTAT_KS, POSITIVE)
    yield_: float = setting(CHEMOSTAT_YIELD, POSITIVE)
    feed: float = setting(CHEMOSTAT_FEED, POSITIVE)
    d_lo: float = setting(CHEMOSTAT_D_BOX[0], described("0 < d_lo < d_hi", _dilution_bound))
    d_hi: float = setting(CHEMOSTAT_D_BOX[1], described("0 < d_lo < d_hi", _dilution_bound))

    def __post_init__(self):
        check_settings(self)

    @property
    def washout_dilution(self) -> float:
        """The dilution rate above which the culture washes out, ``mu(S_f)``."""
        return self.mu_max * self.feed / (self.k_s + self.feed)

    def steady_substrate(self, d: float) -> float:
        """The steady substrate at dilution rate ``d`` (``S_f`` once washed out)."""
        return self.k_s * d / (self.mu_max - d) if d < self.washout_dilution else self.feed

    def steady_productivity(self, d: float) -> float:
        """The steady biomass productivity ``D X = D Y (S_f - S)`` at dilution rate ``d``."""
        return d * self.yield_ * (self.feed - self.steady_substrate(d))

    def best_constant_dilution(self) -> float:
        """The textbook optimum ``D* = mu_max (1 - sqrt(K / (K + S_f)))`` of the steady
        productivity, moved to the nearer edge of the box when outside it (the steady
        productivity rises to ``D*`` and falls after it, so the edge is then the box's best)."""
        d_star = self.mu_max * (1.0 - math.sqrt(self.k_s / (self.k_s + self.feed)))
        return min(max(d_star, self.d_lo), self.d_hi)

    def best_constant_productivity(self) -> float:
        """The productivity of `best_constant_dilution`: the family's yardstick."""
        return self.steady_productivity(self.best_constant_dilution())


def monod_growth(s, parameters: ChemostatParameters = ChemostatParameters()):
    """Specific growth rate ``mu(S)``."""
    return parameters.mu_max * s / (parameters.k_s + s)


def chemostat_vector_field(x, u, parameters: ChemostatParameters = ChemostatParameters()):
    """``dx/dt`` for ``x = (X, S)`` and ``u = (D,)`` or ``u = (D, S_f)``."""
    biomass, substrate = x[0], jnp.maximum(x[1], 0.0)
    dilution = u[0]
    feed = u[1] if u.shape[0] > 1 else parameters.feed
    growth = monod_growth(substrate, parameters) * biomass
    return jnp.stack([growth - dilution * biomass,
                      dilution * (feed - substrate) - growth / parameters.yield_])


def chemostat(feed_input: bool = False, integrator: str = "tsit5", rtol: float = 1e-7,
              atol: float = 1e-9, parameters: ChemostatParameters | None = None) -> Plant:
    """The chemostat as a [`Plant`][jaxmpc.plant.Plant], sampled every 0.1 time units.

    Args:
        feed_input: ``False``: one input ``D``, one output ``X``. ``True``: inputs
            ``(D, S_f)``, outputs ``(X, S)`` (the MIMO example).
        integrator: the plant is not stiff, so the explicit adaptive Tsit5 is the default.
        parameters: its kinetics, feed and dilution box (``None``: the built-in chemostat's).
    """
    parameters = parameters or ChemostatParameters()
    d_box = (parameters.d_lo, parameters.d_hi)
    if feed_input:
        lo = (d_box[0], CHEMOSTAT_FEED_BOX[0])
        hi = (d_box[1], CHEMOSTAT_FEED_BOX[1])
        output, n_y = (lambda x: x), 2
    else:
        lo, hi = d_box
        output, n_y = (lambda x: x[:1]), 1
    return vector_field_plant(functools.partial(chemostat_vector_field, parameters=parameters),
                              output, lo, hi, CHEMOSTAT_TAU, n_x=2, n_y=n_y,
                              integrator=integrator, rtol=rtol, atol=atol,
                              name="chemostat_mimo" if feed_input else "chemostat")


#: Where the learning record starts, and the box of random initial states.
CHEMOSTAT_EXCITATION_X0 = (2.0, 5.0)
CHEMOSTAT_STATE_LO = (0.2, 0.2)
CHEMOSTAT_STATE_HI = (5.0, 9.0)
#: The example study's report window (after the start-up transient).
CHEMOSTAT_WINDOWS = ((15.0, 40.0),)


def _scaled(states, parameters: ChemostatParameters):
    """The built-in chemostat's states ``(X, S)`` moved to a chemostat with another feed and
    yield: ``X`` in units of ``Y S_f``, ``S`` in units of ``S_f`` (the same for the defaults)."""
    sx = parameters.yield_ * parameters.feed / (CHEMOSTAT_YIELD * CHEMOSTAT_FEED)
    ss = parameters.feed / CHEMOSTAT_FEED
    return tuple((round(x * sx, 12), round(s_ * ss, 12)) for x, s_ in states)


def chemostat_spec(feed_input: bool = False, integrator: str = "tsit5", rtol: float = 1e-7,
                   atol: float = 1e-9, mu_max: float = CHEMOSTAT_MU_MAX,
                   k_s: float = CHEMOSTAT_KS, yield_: float = CHEMOSTAT_YIELD,
                   feed: float = CHEMOSTAT_FEED, d_lo: float = CHEMOSTAT_D_BOX[0],
                   d_hi: float = CHEMOSTAT_D_BOX[1]) -> PlantSpec:
    """The chemostat with its experiment defaults (``[plant] name = "chemostat"``; the
    arguments are `chemostat`'s and [`ChemostatParameters`][jaxmpc.plants.chemostat.ChemostatParameters]', all of them
    ``[plant.options]``). Its states and state box scale with the feed and yield.

    The one-input chemostat's reference ``best_constant`` is the steady productivity ``D X``
    at the best constant dilution rate ([`ChemostatParameters.best_constant_dilution`][jaxmpc.plants.chemostat.ChemostatParameters.best_constant_dilution]):
    the yardstick of a study with ``metric = "value"`` and the productivity cost. The
    two-input variant has none (its profit depends on the cost's feed price)."""
    parameters = ChemostatParameters(mu_max, k_s, yield_, feed, d_lo, d_hi)
    references = ({} if feed_input
                  else {"best_constant": parameters.best_constant_productivity()})
    (x0,), box = _scaled([CHEMOSTAT_EXCITATION_X0], parameters), _scaled(
        [CHEMOSTAT_STATE_LO, CHEMOSTAT_STATE_HI], parameters)
    return PlantSpec(chemostat(feed_input, integrator, rtol, atol, parameters),
                     initial_states=_scaled(CHEMOSTAT_INITIAL_STATES, parameters),
                     excitation_x0=x0, state_lo=box[0], state_hi=box[1],
                     references=references, reference_metric="value",
                     windows=CHEMOSTAT_WINDOWS,
                     output_labels=(("biomass X", "substrate S") if feed_input
                                    else ("biomass X",)),
                     input_labels=(("dilution rate D (1/time unit)", "feed concentration S_f")
                                   if feed_input else ("dilution rate D (1/time unit)",)))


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


#: The box chemostat families are drawn from: ``(low, high)`` of ``mu_max``, ``k_s``
#: (drawn log-uniformly), ``yield_``, ``feed``, and ``d_hi`` as a fraction of the washout
#: dilution rate (above 1: the box reaches past washout). ``d_lo`` is 0.05 ``mu_max``.
CHEMOSTAT_FAMILY_BOX = {"mu_max": (0.6, 1.6), "k_s": (0.1, 2.0), "yield_": (0.3, 0.7),
                        "feed": (5.0, 20.0), "d_hi_of_washout": (0.85, 1.02)}


def chemostat_family(n_members: int, seed: int, box: dict | None = None) -> dict[str, dict]:
    """``n_members`` chemostats drawn at random over ``box`` (default
    `CHEMOSTAT_FAMILY_BOX`) from ``seed``: ``{name: [plant.options] table}``, each a
    valid [`chemostat_spec`][jaxmpc.plants.chemostat.chemostat_spec], names ``chemostat_<seed>_<i>``. Families drawn from
    different seeds share no member (a held-out family: another seed)."""
    positive_int(n_members, "n_members")
    positive_int(seed, "seed", minimum=0)
    box = {**CHEMOSTAT_FAMILY_BOX, **(box or {})}
    unknown = sorted(set(box) - set(CHEMOSTAT_FAMILY_BOX))
    if unknown:
        raise ValueError(f"box: unknown parameter(s) {unknown}; known: "
                         f"{sorted(CHEMOSTAT_FAMILY_BOX)}")
    rng = np.random.default_rng([seed, 31])
    members = {}
    for i in range(n_members):
        draw = {}
        for name, (lo, hi) in box.items():
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise ValueError(f"box.{name} must be finite with 0 < low <= high; got "
                                 f"{(lo, hi)!r}")
            draw[name] = float(math.exp(rng.uniform(math.log(lo), math.log(hi)))
                               if name == "k_s" else rng.uniform(lo, hi))
        fraction = draw.pop("d_hi_of_washout")
        parameters = ChemostatParameters(**draw, d_lo=0.05 * draw["mu_max"])
        options = {**draw, "d_lo": parameters.d_lo,
                   "d_hi": fraction * parameters.washout_dilution}
        members[f"chemostat_{seed}_{i}"] = {k: round(v, 6) for k, v in options.items()}
    return members
