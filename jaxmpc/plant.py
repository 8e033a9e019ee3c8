"""Plants: a sampled system ``x[k+1] = step(x[k], u[k])``, ``y[k] = output(x[k])``.

Sample-index convention (used everywhere in jaxmpc, training windows and controller alike):
``y[k]`` is measured at the *start* of sampling interval ``k``, i.e. at time ``k * tau``, and
``u[k]`` is then held constant (zero-order hold) on ``[k tau, (k+1) tau)``. A recorded data set
is therefore two arrays of equal length, ``y: (T, n_y)`` and ``u: (T, n_u)``.

A [`Plant`][jaxmpc.plant.Plant] is built either from a continuous vector field (integrated over one sample by
diffrax, see [`vector_field_plant`][jaxmpc.plant.vector_field_plant]) or from a discrete step function
([`step_plant`][jaxmpc.plant.step_plant]). Everything downstream (excitation, closed loop) only calls
``plant.step`` and ``plant.output``, so the Bailey CSTR is just one instance
(`jaxmpc.plants.bailey_cstr`).
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any, Callable

import numpy as np

from jaxmpc._lazy import diffrax, jax, jnp
from jaxmpc._checks import as_box, positive_int, positive_number

# Status codes of a plant step, kept per scenario inside jit (diffrax's RESULTS collapsed to two).
PLANT_OK = 0
PLANT_SOLVE_FAILED = 1

INTEGRATORS = ("kvaerno5", "tsit5", "rk4", "auto")
#: The adaptive integrators ``"auto"`` chooses from, cheapest first.
AUTO_CANDIDATES = ("tsit5", "kvaerno5")
#: ``"auto"``'s accuracy bound: the largest error relative to ``max(|x|, atol)`` a candidate
#: may make against the reference solve (the bound the tests hold both integrators to against
#: scipy's Radau; the paper's RK4 step fails it).
AUTO_RTOL = 1e-5
_AUTO_CHOICES: dict = {}


@dataclasses.dataclass(frozen=True, eq=False)
class Plant:
    """A sampled plant with an input box.

    Attributes:
        step: ``step(x: (n_x,), u: (n_u,)) -> (x_next: (n_x,), status: int32 scalar)``;
            status is `PLANT_OK` or `PLANT_SOLVE_FAILED` (failure is data in jit).
        output: ``output(x: (n_x,)) -> y: (n_y,)``.
        u_lo: the input box's lower bounds, a NumPy array of shape ``(n_u,)``.
        u_hi: the input box's upper bounds, a NumPy array of shape ``(n_u,)``.
        tau: sampling period.
        n_x: state dimension (static).
        n_u: input dimension (static).
        n_y: output dimension (static).
        name: label used in reports.
        accurate_step: an accurate step of the same plant, kept where ``step`` is a cheap
            discretisation (the paper's single RK4 step) so that [`check_rk4_stability`][jaxmpc.plant.check_rk4_stability]
            can tell where that discretisation is trustworthy (scipy's Radau at the plant's
            ``rtol`` / ``atol``; NumPy in and out, for the Python edge, not for jit);
            ``None`` otherwise.
        integrator: the integrator ``step`` uses (``"auto"`` resolved), ``""`` for a discrete
            step.
        integrator_errors: for ``"auto"``, each candidate's error against the reference
            solve (relative, max over the probe), by name.
    """

    step: Callable[[Any, Any], tuple[Any, Any]]
    output: Callable[[Any], Any]
    u_lo: np.ndarray
    u_hi: np.ndarray
    tau: float
    n_x: int
    n_u: int
    n_y: int
    name: str = "plant"
    accurate_step: Callable[[Any, Any], tuple[Any, Any]] | None = None
    integrator: str = ""
    integrator_errors: dict | None = None

    def check(self, x0) -> None:
        """Run one step and the output map eagerly from ``x0`` at the box centre: raise
        ``ValueError`` (naming the function) for a wrong shape or non-finite values, before
        anything is traced into a long computation."""
        x0 = jnp.asarray(self.check_state(x0)[0])
        u = jnp.asarray(0.5 * (self.u_lo + self.u_hi))
        x_next, _ = self.step(x0, u)
        if jnp.shape(x_next) != (self.n_x,):
            raise ValueError(f"plant step must return a state of shape ({self.n_x},); "
                             f"got {jnp.shape(x_next)}")
        if not bool(jnp.all(jnp.isfinite(x_next))):
            raise ValueError(f"plant step returned non-finite values from x0={x0.tolist()}, "
                             f"u={u.tolist()}: {np.asarray(x_next).tolist()}")
        y = self.output(x0)
        if jnp.shape(y) != (self.n_y,):
            raise ValueError(f"plant output must have shape ({self.n_y},); got {jnp.shape(y)}")
        if not bool(jnp.all(jnp.isfinite(y))):
            raise ValueError(f"plant output is not finite at x0={x0.tolist()}: "
                             f"{np.asarray(y).tolist()}")

    def check_state(self, x0, name: str = "x0") -> np.ndarray:
        """Validate initial states at the Python edge: returns ``(B, n_x)`` float array."""
        arr = np.asarray(x0, dtype=float)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.n_x:
            raise ValueError(
                f"{name} must have shape (n_x,) or (B, n_x) with n_x={self.n_x}; "
                f"got shape {np.shape(x0)}: {x0!r}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite; got {arr.tolist()}")
        return arr


def _rk4(vector_field, x, u, tau):
    k1 = vector_field(x, u)
    k2 = vector_field(x + 0.5 * tau * k1, u)
    k3 = vector_field(x + 0.5 * tau * k2, u)
    k4 = vector_field(x + tau * k3, u)
    return x + tau / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def vector_field_plant(
    vector_field: Callable[[Any, Any], Any],
    output: Callable[[Any], Any],
    u_lo,
    u_hi,
    tau: float,
    n_x: int,
    n_y: int,
    integrator: str = "kvaerno5",
    rtol: float = 1e-6,
    atol: float = 1e-9,
    max_steps: int = 4096,
    post_step: Callable[[Any], Any] | None = None,
    name: str = "plant",
    fixed_steps: int | None = None,
    probe_states=None,
) -> Plant:
    """A plant from a continuous vector field ``dx/dt = vector_field(x, u)`` under zero-order hold.

    Args:
        vector_field: ``(x: (n_x,), u: (n_u,)) -> (n_x,)``, jit-able.
        output: ``(x: (n_x,)) -> (n_y,)``.
        u_lo: the input box's lower bounds, shape ``(n_u,)`` (a scalar for one input).
        u_hi: the input box's upper bounds, shape ``(n_u,)`` (a scalar for one input).
        tau: sampling period (> 0).
        integrator: ``"kvaerno5"`` (default; adaptive, L-stable implicit, for stiff plants),
            ``"tsit5"`` (adaptive explicit, cheaper for non-stiff plants), ``"rk4"`` (one
            classical RK4 step per sample, the paper's discretisation; can be unstable) or
            ``"auto"``: the cheapest of `AUTO_CANDIDATES` whose solve from every
            ``probe_states`` under a random input stays within `AUTO_RTOL` of a
            reference solve (Kvaerno5 at ``rtol = 1e-10``), see [`select_integrator`][jaxmpc.plant.select_integrator].
        rtol: relative tolerance of the adaptive step-size controller.
        atol: absolute tolerance of the adaptive step-size controller.
        max_steps: maximum internal steps per sample; exceeding it is a failed solve.
        fixed_steps: ``None`` (default) adapts the step size to ``rtol``/``atol`` (``"rk4"``:
            one step per sample). An integer takes that many equal steps per sample of
            ``"tsit5"`` or ``"rk4"`` instead: no error control, a fixed and much cheaper cost,
            e.g. for gradients through a model inside a controller (``"rk4"`` is a plain
            ``lax.scan``, about 10x cheaper to differentiate than a diffrax solve). Check its
            accuracy against the adaptive solve.
        post_step: optional map applied to the state after each sample (the paper's RK4 plant
            clamps ``x1 = max(x1, 0)``).
        probe_states: ``(S, n_x)`` the states ``"auto"`` checks from (required for it).

    Raises:
        ValueError: on an unknown integrator, a non-positive ``tau``, a bad input box, or
            ``"auto"`` without probe states or with no candidate accurate enough.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}; got {integrator!r}")
    positive_number(rtol, "rtol")
    positive_number(atol, "atol")
    positive_int(max_steps, "max_steps")
    if integrator == "auto":
        if fixed_steps is not None:
            raise ValueError("integrator='auto' chooses an adaptive integrator; it takes no "
                             f"fixed_steps (got {fixed_steps!r})")
        if probe_states is None:
            raise ValueError("integrator='auto' needs probe_states (S, n_x): the states its "
                             "accuracy check starts from")

        plant_name = name

        def build(integrator_name, rtol=rtol, atol=atol, max_steps=max_steps):
            return vector_field_plant(vector_field, output, u_lo, u_hi, tau, n_x, n_y,
                                      integrator_name, rtol, atol, max_steps, post_step,
                                      name=plant_name)

        # The check compiles three solves: do it once per plant and probe in a process.
        key = (vector_field, output, float(tau), np.asarray(u_lo, float).tobytes(),
               np.asarray(u_hi, float).tobytes(), n_x, n_y, rtol, atol, max_steps, post_step,
               np.asarray(probe_states, float).tobytes())
        if key not in _AUTO_CHOICES:
            _AUTO_CHOICES[key] = select_integrator(build, probe_states, atol=max(atol, 1e-9))
        chosen, errors = _AUTO_CHOICES[key]
        return dataclasses.replace(build(chosen), integrator_errors=dict(errors))
    if not tau > 0:
        raise ValueError(f"tau must be > 0; got {tau!r}")
    lo, hi = as_box(u_lo, u_hi)
    n_x, n_y = positive_int(n_x, "n_x"), positive_int(n_y, "n_y")
    _check_shapes(vector_field, "vector_field", output, n_x, lo.shape[0], n_y)
    post = post_step if post_step is not None else (lambda x: x)
    accurate_step = None

    if fixed_steps is not None:
        fixed_steps = positive_int(fixed_steps, "fixed_steps")
        if integrator == "kvaerno5":
            raise ValueError("fixed_steps needs an explicit integrator ('tsit5' or 'rk4'); "
                             "got integrator='kvaerno5' (an implicit step needs error control)")

    if integrator == "rk4":
        n_sub = 1 if fixed_steps is None else fixed_steps

        def step(x, u):
            def substep(x, _):
                return _rk4(vector_field, x, u, tau / n_sub), None

            x_next = post(jax.lax.scan(substep, x, None, length=n_sub)[0])
            ok = jnp.all(jnp.isfinite(x_next))
            return x_next, jnp.where(ok, PLANT_OK, PLANT_SOLVE_FAILED).astype(jnp.int32)

        # Kept to check, at the Python edge, where the single step is trustworthy.
        accurate_step = _radau_step(vector_field, tau, rtol, atol, post)

    else:
        solver = diffrax.Kvaerno5() if integrator == "kvaerno5" else diffrax.Tsit5()
        term = diffrax.ODETerm(lambda t, x, u: vector_field(x, u))
        if fixed_steps is None:
            controller = diffrax.PIDController(rtol=rtol, atol=atol)
            dt0 = tau / 4
        else:
            controller = diffrax.ConstantStepSize()
            dt0 = tau / fixed_steps
            max_steps = fixed_steps

        def step(x, u):
            solution = diffrax.diffeqsolve(
                term,
                solver,
                t0=0.0,
                t1=tau,
                dt0=dt0,
                y0=x,
                args=u,
                stepsize_controller=controller,
                saveat=diffrax.SaveAt(t1=True),
                max_steps=max_steps,
                throw=False,  # failure is data: the status travels with the scenario
            )
            x_next = post(solution.ys[-1])
            ok = (solution.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(x_next))
            return x_next, jnp.where(ok, PLANT_OK, PLANT_SOLVE_FAILED).astype(jnp.int32)

    return Plant(step, output, lo, hi, float(tau), int(n_x), lo.shape[0], int(n_y), name,
                 accurate_step, integrator)


def select_integrator(build: Callable[..., Plant], probe_states, rtol: float = AUTO_RTOL,
                      atol: float = 1e-9, n_samples: int = 200, seed: int = 0,
                      candidates=AUTO_CANDIDATES) -> tuple[str, dict]:
    """The cheapest accurate integrator for a plant, by an accuracy check.

    ``build(integrator, rtol=..., atol=..., max_steps=...) -> Plant`` builds the plant with an
    integrator. From every state of ``probe_states: (S, n_x)``, ``n_samples`` samples under one
    random piecewise-constant input in the box (seeded by ``seed``) are solved by each
    candidate, cheapest first, and by the reference (Kvaerno5 at ``rtol = 1e-10``); the first
    candidate whose largest error relative to ``max(|x_ref|, atol)`` is at most ``rtol``
    wins. Returns ``(name, {candidate: error})`` (the candidates checked).

    Raises:
        ValueError: no candidate is accurate enough (the errors are in the message).
    """
    from jaxmpc.excitation import random_piecewise_constant  # the excitation builds on plants

    reference = build("kvaerno5", rtol=1e-10, atol=1e-13, max_steps=1 << 16)
    states = jnp.asarray(reference.check_state(probe_states, "probe_states"))
    u = random_piecewise_constant(jax.random.PRNGKey(seed), n_samples, reference.u_lo,
                                  reference.u_hi, 1, 20).astype(states.dtype)

    def trajectories(plant):
        return np.asarray(jax.jit(jax.vmap(lambda x0: simulate(plant, x0, u)[0]))(states))

    truth = trajectories(reference)
    scale = np.maximum(np.abs(truth), atol)
    errors = {}
    for name in candidates:
        error = float(np.max(np.abs(trajectories(build(name)) - truth) / scale))
        errors[name] = error if np.isfinite(error) else float("inf")
        if errors[name] <= rtol:
            return name, errors
    raise ValueError(f"integrator='auto': no integrator of {tuple(candidates)} stays within "
                     f"rtol={rtol} of the reference solve: errors {errors}")


def _check_shapes(step, step_name: str, output, n_x: int, n_u: int, n_y: int) -> None:
    """Trace ``step(x: (n_x,), u: (n_u,))`` and ``output(x)`` on abstract values (nothing
    is computed) and raise ``ValueError`` naming the function whose shape is wrong."""
    x = jax.ShapeDtypeStruct((n_x,), jnp.float32)
    u = jax.ShapeDtypeStruct((n_u,), jnp.float32)
    for name, fn, args, shape in ((step_name, step, (x, u), (n_x,)),
                                  ("output", output, (x,), (n_y,))):
        try:
            out = jax.eval_shape(fn, *args)
        except Exception as err:  # a user function can fail in any way; say which one
            raise ValueError(f"plant {name} failed on x: ({n_x},)"
                             + (f", u: ({n_u},)" if len(args) == 2 else "") + f": {err}") from err
        if getattr(out, "shape", None) != shape:
            raise ValueError(f"plant {name} must return an array of shape {shape}; got "
                             f"{getattr(out, 'shape', out)!r}")


def step_plant(
    step: Callable[[Any, Any], Any],
    output: Callable[[Any], Any],
    u_lo,
    u_hi,
    tau: float,
    n_x: int,
    n_y: int,
    name: str = "plant",
) -> Plant:
    """A plant from a discrete step function ``x_next = step(x, u)`` (no integrator involved).

    A non-finite next state is reported as `PLANT_SOLVE_FAILED` for that scenario.
    """
    if not tau > 0:
        raise ValueError(f"tau must be > 0; got {tau!r}")
    lo, hi = as_box(u_lo, u_hi)
    n_x, n_y = positive_int(n_x, "n_x"), positive_int(n_y, "n_y")
    _check_shapes(step, "step", output, n_x, lo.shape[0], n_y)

    def checked_step(x, u):
        x_next = step(x, u)
        ok = jnp.all(jnp.isfinite(x_next))
        return x_next, jnp.where(ok, PLANT_OK, PLANT_SOLVE_FAILED).astype(jnp.int32)

    return Plant(checked_step, output, lo, hi, float(tau), int(n_x), lo.shape[0], int(n_y), name)


def simulate(plant: Plant, x0, u):
    """Open-loop simulation as one ``lax.scan``.

    Args:
        x0: ``(n_x,)`` initial state.
        u: ``(T, n_u)`` inputs, ``u[k]`` held on ``[k tau, (k+1) tau)``.

    Returns:
        ``(x, y, status)``: states ``(T + 1, n_x)`` (``x[k]`` at time ``k tau``), outputs
        ``y: (T, n_y)`` with ``y[k] = output(x[k])`` (measured before ``u[k]`` is applied), and
        the worst plant status over the run (int32 scalar).
    """

    def body(carry, u_k):
        x, status = carry
        x_next, step_status = plant.step(x, u_k)
        return (x_next, jnp.maximum(status, step_status)), (x, plant.output(x))

    (x_last, status), (xs, ys) = jax.lax.scan(body, (x0, jnp.int32(PLANT_OK)), u)
    return jnp.concatenate([xs, x_last[None]], axis=0), ys, status


def _radau_step(vector_field, tau: float, rtol: float, atol: float, post):
    """An accurate step of ``vector_field`` over ``tau`` for checks at the Python edge:
    scipy's Radau on the jitted field (NumPy in and out, not for jit). A compiled implicit
    solve costs seconds of compilation for the few steps a check takes; this takes
    milliseconds."""
    field = jax.jit(vector_field)

    def step(x, u):
        from scipy.integrate import solve_ivp

        u = jnp.asarray(u)
        solution = solve_ivp(lambda t, x: np.asarray(field(jnp.asarray(x), u)), (0.0, tau),
                             np.asarray(x, dtype=float), method="Radau", rtol=rtol,
                             atol=atol)
        x_next = np.asarray(post(jnp.asarray(solution.y[:, -1])))
        ok = solution.success and bool(np.all(np.isfinite(x_next)))
        return x_next, PLANT_OK if ok else PLANT_SOLVE_FAILED

    return step


def check_rk4_stability(plant: Plant, x0s, rtol: float = 0.05) -> list[int]:
    """Warn where the paper's single RK4 step is outside its stable region.

    For a plant built with ``integrator="rk4"``, compares one RK4 step from each state in
    ``x0s: (B, n_x)`` (input at the box centre and at both bounds) with an accurate adaptive
    step; returns the indices whose relative difference exceeds ``rtol`` and issues a
    ``UserWarning`` naming them. Other plants return ``[]``.
    """
    accurate_step = plant.accurate_step
    if accurate_step is None:
        return []
    x0s = plant.check_state(x0s, "x0s")
    inputs = (plant.u_lo, 0.5 * (plant.u_lo + plant.u_hi), plant.u_hi)
    # Every (state, input) pair in one compiled call: one small program, not one a pair.
    pairs_x = np.repeat(x0s, len(inputs), axis=0)
    pairs_u = np.tile(np.stack(inputs), (len(x0s), 1))
    fast = np.asarray(jax.jit(jax.vmap(plant.step))(jnp.asarray(pairs_x), jnp.asarray(
        pairs_u))[0]).reshape(len(x0s), len(inputs), -1)  # (state, input, n_x)
    bad = []
    for i in range(len(x0s)):
        for j, u in enumerate(inputs):
            accurate = np.asarray(accurate_step(x0s[i], u)[0])
            scale = np.maximum(np.abs(accurate), 1e-3)
            if not np.all(np.abs(fast[i, j] - accurate) <= rtol * scale):
                bad.append(i)
                break
    if bad:
        warnings.warn(
            f"one RK4 step of tau={plant.tau} is unstable from initial state(s) "
            f"{[x0s[i].tolist() for i in bad]} (differs from an accurate solve by more than "
            f"{rtol:.0%}); use integrator='kvaerno5'",
            UserWarning,
            stacklevel=2,
        )
    return bad


@dataclasses.dataclass(frozen=True, eq=False)
class PlantSpec:
    """A plant with the defaults an experiment needs (what ``[plant]`` in a config builds).

    Attributes:
        plant: the [`Plant`][jaxmpc.plant.Plant].
        initial_states: ``(S, n_x)`` default closed-loop initial states.
        excitation_x0: ``(n_x,)`` the state the learning record starts from.
        state_lo: ``(n_x,)`` the lower corner of the box random or grid initial states are
            drawn from.
        state_hi: ``(n_x,)`` that box's upper corner.
        references: named reference values (e.g. a known optimum) of ``reference_metric``,
            which reports and figures compare against; none: no comparison.
        reference_metric: what the references measure: ``"mean_y"``, the mean of output 0
            (drawn on the closed-loop figures), or ``"value"``, ``-cost`` over the window
            (for a plant whose objective is not an output's mean, e.g. a productivity).
        windows: ``((t_start, t_end), ...)`` the time windows reports average the output over
            (clipped to the run); none: the second half of the run.
        output_labels: ``(n_y,)`` what each output is, with its unit, for figures' axes
            (e.g. ``"C_B (mol/L)"``); none: ``"output y[i]"``.
        input_labels: ``(n_u,)`` what each input is, with its unit (e.g.
            ``"dilution rate F/V (1/min)"``); none: ``"input u[j]"``.
        time_unit: the unit of the plant's time (``tau``, ``t_final``, the windows), e.g.
            ``"min"``; none: ``"time units"``.

    Raises:
        ValueError: a state of the wrong length or a non-finite value (named).
    """

    plant: Plant
    initial_states: tuple[tuple[float, ...], ...] = ()
    excitation_x0: tuple[float, ...] = ()
    state_lo: tuple[float, ...] = ()
    state_hi: tuple[float, ...] = ()
    references: dict = dataclasses.field(default_factory=dict)
    windows: tuple[tuple[float, float], ...] = ()
    reference_metric: str = "mean_y"
    output_labels: tuple[str, ...] = ()
    input_labels: tuple[str, ...] = ()
    time_unit: str = ""

    def __post_init__(self):
        if not isinstance(self.plant, Plant):
            raise ValueError(f"PlantSpec.plant must be a Plant; got {self.plant!r}")
        n_x = self.plant.n_x
        if self.initial_states:
            self.plant.check_state(self.initial_states, "initial_states")
        for name in ("excitation_x0", "state_lo", "state_hi"):
            value = getattr(self, name)
            if value and np.shape(value) != (n_x,):
                raise ValueError(f"{name} must have {n_x} entries; got {value!r}")
        if self.state_lo and self.state_hi and np.any(np.asarray(self.state_lo)
                                                      > np.asarray(self.state_hi)):
            raise ValueError(f"state_lo must be <= state_hi; got {self.state_lo!r}, "
                             f"{self.state_hi!r}")
        if self.reference_metric not in ("mean_y", "value"):
            raise ValueError(f"reference_metric must be 'mean_y' or 'value'; got "
                             f"{self.reference_metric!r}")
        for name, value in self.references.items():
            if not (isinstance(name, str) and np.isfinite(value)):
                raise ValueError(f"references must map names to finite numbers; got "
                                 f"{name!r}: {value!r}")
        for window in self.windows:
            if len(window) != 2 or not window[0] < window[1]:
                raise ValueError(f"windows must be (start, end) pairs with start < end; "
                                 f"got {window!r}")
        for name, count in (("output_labels", self.plant.n_y), ("input_labels", self.plant.n_u)):
            labels = getattr(self, name)
            if labels and (len(labels) != count
                           or not all(isinstance(label, str) and label for label in labels)):
                raise ValueError(f"{name} must be {count} non-empty strings; got {labels!r}")
        if not isinstance(self.time_unit, str):
            raise ValueError(f"time_unit must be a string; got {self.time_unit!r}")

    def output_label(self, i: int) -> str:
        """Output ``i``'s axis label: its declared label, else ``"output y[i]"``."""
        return self.output_labels[i] if self.output_labels else f"output y[{i}]"

    def input_label(self, j: int) -> str:
        """Input ``j``'s axis label: its declared label, else ``"input u[j]"``."""
        return self.input_labels[j] if self.input_labels else f"input u[{j}]"

    @property
    def time_label(self) -> str:
        """The time axis' label, with its unit: ``"time (min)"``, ``"time (time units)"``."""
        return f"time ({self.time_unit or 'time units'})"

    @staticmethod
    def of(value, where: str = "plant factory") -> "PlantSpec":
        """``value`` as a spec: a [`PlantSpec`][jaxmpc.plant.PlantSpec] as it is, a bare [`Plant`][jaxmpc.plant.Plant] with no
        defaults; ``ValueError`` naming ``where`` for anything else."""
        if isinstance(value, PlantSpec):
            return value
        if isinstance(value, Plant):
            return PlantSpec(value)
        raise ValueError(f"{where} must return a jaxmpc Plant or PlantSpec; got "
                         f"{type(value).__name__}: {value!r}")
