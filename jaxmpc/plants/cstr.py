"""The Bailey CSTR with parallel reactions R -> P1, R -> P2 (the paper's test case).

    x1' = 1 - 1e4 x1^2 exp(-1/x3) - 400 x1 exp(-0.55/x3) - x1
    x2' = 1e4 x1^2 exp(-1/x3) - x2
    x3' = u - x3
    y = x2 (product concentration), u in [0.049, 0.449], tau = 0.02.
"""

from __future__ import annotations

from jaxmpc._lazy import jnp
from jaxmpc.plant import Plant, PlantSpec, vector_field_plant

CSTR_U_LO = 0.049
CSTR_U_HI = 0.449
CSTR_TAU = 0.02
#: Best steady output, u = 0.1491 (independent float64 computation, docs/cstr.md).
CSTR_Y_STEADY_OPT = 0.084638
#: Best periodic operation (period average), about +14.6 % over the steady optimum.
CSTR_Y_PERIODIC_OPT = 0.09700

#: The nine initial states of the reference study.
CSTR_INITIAL_STATES = (
    (0.05, 0.05, 0.10),
    (0.2, 0.1, 0.1),
    (0.5, 0.0, 0.3),
    (0.1, 0.2, 0.15),
    (0.3, 0.05, 0.05),
    (0.08, 0.08, 0.4),
    (0.0, 0.0, 0.2),
    (0.15, 0.12, 0.25),
    (0.4, 0.3, 0.12),
)


def cstr_vector_field(x, u):
    """``dx/dt`` for state ``x: (3,)`` and input ``u: (1,)``."""
    x1, x2, x3 = x[0], x[1], x[2]
    r1 = 1e4 * x1**2 * jnp.exp(-1.0 / x3)
    r2 = 400.0 * x1 * jnp.exp(-0.55 / x3)
    return jnp.stack([1.0 - r1 - r2 - x1, r1 - x2, u[0] - x3])


def cstr_output(x):
    """``y = (x2,)``."""
    return x[1:2]


def _clamp_reactant(x):
    # The paper's code clamps the reactant after each RK4 step.
    return x.at[0].set(jnp.maximum(x[0], 0.0))


def bailey_cstr(integrator: str = "kvaerno5", rtol: float = 1e-6, atol: float = 1e-9,
                max_steps: int = 4096, fixed_steps: int | None = None) -> Plant:
    """The CSTR as a [`Plant`][jaxmpc.plant.Plant].

    ``max_steps`` bounds the solver's internal steps per sample (more is a failed solve); a
    small bound (e.g. 64: one sample needs some 20 steps at the default tolerances) makes gradients
    through the solve much cheaper, as the perfect-model reference controller needs.

    ``fixed_steps`` replaces the adaptive step by that many equal solver steps per sample (see
    [`vector_field_plant`][jaxmpc.plant.vector_field_plant]): ``bailey_cstr("rk4", fixed_steps=8)`` (RK4 of
    tau / 8) is stable over the box and is the cheap model the perfect-model reference
    controller differentiates through (tests/test_plant.py checks it against the adaptive
    solve).

    ``integrator="rk4"`` reproduces the paper's discretisation (one RK4 step of ``tau`` then
    ``x1 = max(x1, 0)``); it is unstable for hot, reactant-rich states such as (0.5, 0, 0.3).
    ``integrator="auto"`` takes the cheapest adaptive integrator that passes the accuracy check
    from the nine reference states ([`select_integrator`][jaxmpc.plant.select_integrator]; on this plant
    Tsit5, some 40x cheaper per sample than Kvaerno5).
    """
    return vector_field_plant(
        cstr_vector_field,
        cstr_output,
        CSTR_U_LO,
        CSTR_U_HI,
        CSTR_TAU,
        n_x=3,
        n_y=1,
        integrator=integrator,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        post_step=_clamp_reactant if integrator == "rk4" else None,
        name="bailey_cstr",
        fixed_steps=fixed_steps,
        probe_states=CSTR_INITIAL_STATES,
    )


#: Start of the learning record.
CSTR_EXCITATION_X0 = (0.1, 0.1, 0.15)
#: The box random initial states are drawn from (the reference study's).
CSTR_STATE_LO = (0.0, 0.0, 0.05)
CSTR_STATE_HI = (0.5, 0.3, 0.4)
#: The paper's report windows, and the long-run one.
CSTR_WINDOWS = ((2.0, 10.0), (6.0, 10.0), (10.0, 20.0))


def cstr_spec(integrator: str = "kvaerno5", rtol: float = 1e-6, atol: float = 1e-9,
              max_steps: int = 4096, fixed_steps: int | None = None) -> PlantSpec:
    """The CSTR with its experiment defaults: the nine reference initial states, the state
    box, the excitation start and the steady and periodic optima (``[plant] name = "cstr"``;
    the arguments are [`bailey_cstr`][jaxmpc.plants.cstr.bailey_cstr]'s, ``[plant.options]`` in a config)."""
    return PlantSpec(
        bailey_cstr(integrator, rtol, atol, max_steps, fixed_steps),
        initial_states=CSTR_INITIAL_STATES,
        excitation_x0=CSTR_EXCITATION_X0,
        state_lo=CSTR_STATE_LO,
        state_hi=CSTR_STATE_HI,
        references={"steady_opt": CSTR_Y_STEADY_OPT, "periodic_opt": CSTR_Y_PERIODIC_OPT},
        windows=CSTR_WINDOWS,
        # The model is dimensionless: x2 a concentration, x3 a temperature that follows u.
        output_labels=("product concentration y = x2 (-)",),
        input_labels=("temperature input u (-)",),
        time_unit="dimensionless",
    )
