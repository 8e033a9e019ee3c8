"""The isothermal Van de Vusse reactor: a CSTR with the series-parallel reactions
A -> B -> C and 2 A -> D, where B is the product (the third built-in plant).

    C_A' = -k1 C_A - k3 C_A^2 + u (C_Af - C_A)
    C_B' =  k1 C_A - k2 C_B   - u C_B

Input: the dilution rate ``u = F / V`` (1/min). Output: ``C_B`` (mol/L), the product, whose
mean is the economic objective. The parameters are the benchmark's (Sistu and Bequette
1991; Bequette, *Process Control: Modeling, Design and Simulation*, 2003): ``k1 = 5/6``,
``k2 = 5/3`` (1/min), ``k3 = 1/6`` (L/(mol min)), ``C_Af = 10`` mol/L, whose published
operating point is ``u = 4/7``, ``C_A = 3``, ``C_B = 1.117``.

Unlike the Bailey CSTR its best operation is steady and unlike the chemostat it has no
cliff: the steady ``C_B`` rises with the dilution rate (more A reaches the reactor), peaks,
then falls (B is washed out before it forms): the steady-state gain changes sign at the
optimum, the classic difficulty of this benchmark for a linear controller. The steady
optimum has a closed form ([`van_de_vusse_steady_optimum`][jaxmpc.plants.van_de_vusse.van_de_vusse_steady_optimum]).
"""

from __future__ import annotations

import math

from jaxmpc._lazy import jnp
from jaxmpc.plant import Plant, PlantSpec, vector_field_plant

VDV_K1 = 5.0 / 6.0
VDV_K2 = 5.0 / 3.0
VDV_K3 = 1.0 / 6.0
VDV_FEED = 10.0
VDV_TAU = 0.05
#: The dilution-rate box (1/min): the steady optimum (1.29) is inside, far from both edges.
VDV_U_LO = 0.2
VDV_U_HI = 3.0
#: The published operating point (Bequette 2003): u = 4/7 gives C_A = 3, C_B = 1.117.
VDV_OPERATING_POINT = (4.0 / 7.0, 3.0, 1.117)

#: Initial states (C_A, C_B) of the default study: lean, rich, product-laden, ...
VDV_INITIAL_STATES = (
    (3.0, 1.117),
    (1.0, 0.2),
    (6.0, 0.5),
    (0.5, 1.4),
    (8.0, 0.0),
    (2.0, 1.0),
)
VDV_EXCITATION_X0 = (3.0, 1.117)
VDV_STATE_LO = (0.5, 0.0)
VDV_STATE_HI = (8.0, 1.5)
#: The report window: after the start-up transient (a few residence times).
VDV_WINDOWS = ((5.0, 15.0),)


def van_de_vusse_vector_field(x, u):
    """``dx/dt`` for ``x = (C_A, C_B)`` and ``u = (F / V,)``."""
    c_a, c_b = x[0], x[1]
    dilution = u[0]
    return jnp.stack([-VDV_K1 * c_a - VDV_K3 * c_a**2 + dilution * (VDV_FEED - c_a),
                      VDV_K1 * c_a - VDV_K2 * c_b - dilution * c_b])


def van_de_vusse_steady_state(u: float) -> tuple[float, float]:
    """The steady ``(C_A, C_B)`` at the dilution rate ``u`` (the positive root of the
    quadratic ``k3 C_A^2 + (k1 + u) C_A - u C_Af = 0``)."""
    b = VDV_K1 + u
    c_a = (-b + math.sqrt(b * b + 4.0 * VDV_K3 * u * VDV_FEED)) / (2.0 * VDV_K3)
    return c_a, VDV_K1 * c_a / (VDV_K2 + u)


def van_de_vusse_steady_optimum(lo: float = VDV_U_LO, hi: float = VDV_U_HI,
                                tol: float = 1e-12) -> tuple[float, float]:
    """The dilution rate in ``[lo, hi]`` with the largest steady ``C_B``, and that ``C_B``:
    the steady ``C_B`` is unimodal in ``u`` on the box, so a golden-section search finds it
    to ``tol``."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    while b - a > tol:
        left, right = b - ratio * (b - a), a + ratio * (b - a)
        if van_de_vusse_steady_state(left)[1] < van_de_vusse_steady_state(right)[1]:
            a = left
        else:
            b = right
    u = 0.5 * (a + b)
    return u, van_de_vusse_steady_state(u)[1]


#: The best steady product concentration over the box, and its dilution rate.
VDV_U_STEADY_OPT, VDV_Y_STEADY_OPT = van_de_vusse_steady_optimum()


def van_de_vusse(integrator: str = "tsit5", rtol: float = 1e-7, atol: float = 1e-9) -> Plant:
    """The Van de Vusse reactor as a [`Plant`][jaxmpc.plant.Plant]: one input ``F / V`` in
    ``[0.2, 3.0]`` 1/min, one output ``C_B``, sampled every 0.05 min. Not stiff at these
    rates (the fastest eigenvalue is some -6 1/min), so the explicit adaptive Tsit5 is the
    default."""
    return vector_field_plant(van_de_vusse_vector_field, lambda x: x[1:2], VDV_U_LO, VDV_U_HI,
                              VDV_TAU, n_x=2, n_y=1, integrator=integrator, rtol=rtol,
                              atol=atol, name="van_de_vusse", probe_states=VDV_INITIAL_STATES)


def van_de_vusse_spec(integrator: str = "tsit5", rtol: float = 1e-7,
                      atol: float = 1e-9) -> PlantSpec:
    """The Van de Vusse reactor with its experiment defaults (``[plant] name =
    "van_de_vusse"``; the arguments are `van_de_vusse`'s): the six initial states,
    the state box, the excitation start (the published operating point) and its best steady
    ``C_B`` as the reference ``steady_opt``."""
    return PlantSpec(van_de_vusse(integrator, rtol, atol), initial_states=VDV_INITIAL_STATES,
                     excitation_x0=VDV_EXCITATION_X0, state_lo=VDV_STATE_LO,
                     state_hi=VDV_STATE_HI, references={"steady_opt": VDV_Y_STEADY_OPT},
                     windows=VDV_WINDOWS, output_labels=("product C_B (mol/L)",),
                     input_labels=("dilution rate F/V (1/min)",), time_unit="min")
