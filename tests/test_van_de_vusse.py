"""The third built-in plant against independent references: scipy Radau on its vector field
written in NumPy, the published operating point (Sistu and Bequette 1991; Bequette 2003:
u = 4/7 1/min gives C_A = 3, C_B = 1.117 mol/L), and its steady optimum against scipy's
bounded scalar minimiser on the closed-form steady state and a grid of constant inputs on the
plant itself."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from jaxmpc.excitation import random_piecewise_constant
from jaxmpc.plant import PLANT_OK, simulate
from jaxmpc.plants import BUILTIN_PLANTS
from jaxmpc.plants.van_de_vusse import (
    VDV_INITIAL_STATES,
    VDV_OPERATING_POINT,
    VDV_U_STEADY_OPT,
    VDV_Y_STEADY_OPT,
    van_de_vusse,
    van_de_vusse_spec,
    van_de_vusse_steady_state,
)


def numpy_van_de_vusse(x, u):
    """The reactor as published (k1 = 5/6, k2 = 5/3, k3 = 1/6, C_Af = 10), in NumPy."""
    k1, k2, k3, feed = 5 / 6, 5 / 3, 1 / 6, 10.0
    return np.array([-k1 * x[0] - k3 * x[0] ** 2 + u * (feed - x[0]),
                     k1 * x[0] - k2 * x[1] - u * x[1]])


def radau(x0, u, tau):
    xs = [np.asarray(x0, float)]
    for u_k in np.asarray(u)[:, 0]:
        sol = solve_ivp(lambda t, x: numpy_van_de_vusse(x, u_k), (0.0, tau), xs[-1],
                        method="Radau", rtol=1e-11, atol=1e-13)
        xs.append(sol.y[:, -1])
    return np.stack(xs)


@pytest.mark.parametrize("x0", VDV_INITIAL_STATES[:3])
def test_van_de_vusse_matches_radau(x0):
    plant = van_de_vusse()
    u = np.asarray(random_piecewise_constant(jax.random.PRNGKey(5), 120, plant.u_lo,
                                             plant.u_hi, 1, 20))
    xs, ys, status = jax.jit(lambda x, u: simulate(plant, x, u))(jnp.asarray(x0), u)
    ref = radau(x0, u, plant.tau)
    assert int(status) == PLANT_OK
    np.testing.assert_allclose(np.asarray(xs), ref, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(np.asarray(ys)[:, 0], ref[:-1, 1], rtol=1e-6, atol=1e-8)


def test_the_published_operating_point_is_its_steady_state():
    u, c_a, c_b = VDV_OPERATING_POINT
    assert van_de_vusse_steady_state(u) == pytest.approx((c_a, c_b), abs=5e-4)
    plant = van_de_vusse()
    hold = np.full((400, 1), u)  # 20 min, some 40 residence times
    xs, _, status = jax.jit(lambda x, u: simulate(plant, x, u))(jnp.asarray([8.0, 0.0]), hold)
    assert int(status) == PLANT_OK
    np.testing.assert_allclose(np.asarray(xs[-1]), [c_a, c_b], atol=5e-4)


def test_the_steady_optimum_is_the_best_constant_input():
    # scipy's bounded minimiser on the closed-form steady state ...
    best = minimize_scalar(lambda u: -van_de_vusse_steady_state(u)[1], bounds=(0.2, 3.0),
                           method="bounded", options={"xatol": 1e-10})
    assert VDV_U_STEADY_OPT == pytest.approx(best.x, abs=1e-6)
    assert VDV_Y_STEADY_OPT == pytest.approx(-best.fun, abs=1e-9)
    assert VDV_Y_STEADY_OPT == pytest.approx(1.2660, abs=1e-4)
    # ... and a grid of constant inputs held on the plant: none beats it, the nearest matches.
    plant = van_de_vusse()
    grid = np.linspace(plant.u_lo[0], plant.u_hi[0], 57)
    hold = jax.jit(jax.vmap(lambda d: simulate(plant, jnp.asarray([3.0, 1.117]),
                                               jnp.full((400, 1), d))[1][-1, 0]))
    c_b = np.asarray(hold(jnp.asarray(grid)))
    assert c_b.max() <= VDV_Y_STEADY_OPT + 1e-7
    assert c_b.max() == pytest.approx(VDV_Y_STEADY_OPT, abs=2e-3)
    assert abs(grid[c_b.argmax()] - VDV_U_STEADY_OPT) <= grid[1] - grid[0]


def test_van_de_vusse_is_a_built_in_plant_with_its_reference():
    spec = BUILTIN_PLANTS["van_de_vusse"]()
    assert spec.references == {"steady_opt": VDV_Y_STEADY_OPT}
    assert spec.plant.n_u == spec.plant.n_y == 1 and spec.plant.n_x == 2
    assert van_de_vusse_spec(integrator="kvaerno5").plant.integrator == "kvaerno5"


@pytest.mark.slow  # a whole jaxmpc run: in the slow suite, to keep the default one under 10 min
def test_van_de_vusse_runs_from_jaxmpc_run_with_its_config(tmp_path):
    import json

    from jaxmpc.cli import main

    tiny = ["excitation.n_samples=3000", "surrogate.forest.n_estimators=8",
            "surrogate.forest.max_leaf_nodes=200", "closed_loop.t_final=6.0"]
    argv = ["run", "van_de_vusse", "--out", str(tmp_path / "vdv"), "--no-plots"]
    assert main(argv + [arg for change in tiny for arg in ("--set", change)]) == 0
    metrics = json.loads((tmp_path / "vdv" / "metrics.json").read_text())
    assert metrics["plant"] == "van_de_vusse" and not metrics["failed_scenarios"]
    assert metrics["references"] == {"steady_opt": VDV_Y_STEADY_OPT}
    # From the data alone the controller ends near the best steady product concentration.
    assert metrics["fraction_of"]["steady_opt"][list(metrics["average"])[-1]] > 0.8
