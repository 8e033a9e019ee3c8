"""Controllers for a plant that runs outside Python's loop, learned from recorded data.

[`load_recording`][jaxmpc.live.load_recording] reads ``y`` and ``u`` columns from a CSV or NPZ file;
[`LiveController`][jaxmpc.live.LiveController] is called once per sample with the latest measurements,
``u = controller(y_past, u_past)``, and keeps its own warm start and random key between
calls. It runs the same jitted decision (and guard) as the batched closed loop, so a plant
driven step by step gets the same inputs as [`jaxmpc.closed_loop.closed_loop`][jaxmpc.closed_loop.closed_loop].

Latency: one decision is a small computation, and on a multi-core CPU XLA splits it over its
thread pool, whose hand-offs then cost more than the work (and vary with the other cores'
load). ``LiveController(..., isolate=True)`` runs the decisions in a worker process that
pins itself to one core before its JAX starts, with no pinning of the caller's process; or
pin the whole process to one core before JAX starts, e.g. ``taskset -c 2 python my_loop.py``
or ``os.sched_setaffinity(0, {2})`` before the first JAX computation
(``python -m benchmarks.latency`` measures all three; see the README, "Speed and scale").
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxmpc._checks import as_signal, non_negative_number
from jaxmpc.consistency import initial_trust
from jaxmpc.costs import check_cost
from jaxmpc.guard import Guard
from jaxmpc.loaders import read_csv_columns, read_npz
from jaxmpc.protocol import Observation, RecedingHorizon
from jaxmpc.receding_horizon import PlanState, receding_horizon_step


def load_recording(path: str | Path, y_columns: Sequence[str], u_columns: Sequence[str]):
    """``(y: (T, n_y), u: (T, n_u))`` from a CSV file with a header row, or an NPZ file.

    In a CSV the named columns are read; in an NPZ each name is an array of shape ``(T,)``.

    Raises:
        ValueError: a missing file or column (named), a non-numeric or empty cell (row and
            column named), NaN/inf values, or columns of different lengths.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"recording not found: {str(path)!r}")
    names = list(y_columns) + list(u_columns)
    if path.suffix == ".npz":
        data = read_npz(path, "recording")  # sizes checked from the headers, no pickle
        missing = [n for n in names if n not in data]
        if missing:
            raise ValueError(f"{path.name}: missing column(s) {missing}; has {sorted(data)}")
        columns = {}
        for n in names:
            raw = data[n]
            if raw.dtype.kind not in "biuf":
                raise ValueError(f"{path.name}: column {n!r} is not numeric (dtype "
                                 f"{raw.dtype})")
            columns[n] = np.asarray(raw, dtype=float)
        if any(c.shape[0] == 0 if c.ndim else True for c in columns.values()):
            raise ValueError(f"{path.name}: needs at least one data row (a column is empty "
                             f"or not an array of samples)")
    else:
        columns = read_csv_columns(path, names, "recording")
    lengths = {n: c.shape for n, c in columns.items()}
    if len({s for s in lengths.values()}) != 1:
        raise ValueError(f"{path.name}: columns have different shapes {lengths}")
    y = as_signal(np.stack([columns[n] for n in y_columns], axis=1), f"{path.name} y columns")
    u = as_signal(np.stack([columns[n] for n in u_columns], axis=1), f"{path.name} u columns")
    return y, u


class LiveController:
    """Step-by-step controller: ``u = controller(y_past, u_past)``.

    Args:
        controller: any [`RecedingHorizon`][jaxmpc.protocol.RecedingHorizon] (a cost-identification,
            learned-dynamics or model controller, e.g. from
            [`load_controller`][jaxmpc.persistence.load_controller]).
        params: the controller's parameters (the surrogate's, the NARX model's, ``None``).
        key: ``jax.random`` key for the multi-start search (split once per call, as the
            batched closed loop does).
        guard: optional `Guard` (with its consistency guard,
            [`jaxmpc.consistency`][jaxmpc.consistency]).
        cost: optional horizon cost ``cost(y_future, u_future)``: each call then scores the
            decision made ``N`` calls earlier on ``(y_past, u_past)``, its realised horizon,
            for the consistency guard, as the batched closed loop does.
        isolate: run the decisions in a worker process of their own, pinned to one core
            (``core``; default the last core this process may use) before its JAX starts, so
            that XLA runs each decision on one thread: on a multi-core CPU a decision split
            over XLA's thread pool pays more in hand-offs than it saves, and waits on the
            other cores' load (module docstring). The caller's process is not pinned; each
            call costs one round trip through a pipe. Start-up takes a few seconds (the worker
            imports JAX and compiles the decision); `close` (or ``with``) stops it.
        core: the core of the isolated worker.
        spin_s: with ``isolate``, how long (seconds) each side of the pipe busy-polls for the
            other's message before it sleeps in a blocking read. A process that sleeps pays
            a wake-up on every message (on a virtual machine, a halted vCPU's wake-up: about
            0.1 ms a round trip here); polling skips it while calls come within ``spin_s``
            of each other, at the price of the worker's core being busy for ``spin_s`` after
            each decision. ``0`` never polls, nor does a process that may use one core only
            (its poll would take the core from the other side). `spin_s` is the value
            in use.

    Call with ``y_past: (N, n_y)`` = the last ``N`` measurements including the current one,
    ``u_past: (N, n_u)`` = the last ``N`` applied inputs, and ``x: (n_x,)`` the plant state
    for a controller that decides on it (the model method; not with ``isolate``). Returns
    ``u: (n_u,)`` (NumPy). The latest decision's diagnostics are in `last`.

    Raises:
        ValueError: parameters of another feature width, a cost of the wrong shape, a core
            this process may not use (named), windows of the wrong shape at each call.
    """

    def __init__(self, controller: RecedingHorizon, params, key, guard: Guard | None = None,
                 cost=None, isolate: bool = False, core: int | None = None,
                 spin_s: float = 0.002):
        controller.check_params(params)
        spin_s = non_negative_number(spin_s, "spin_s")
        if cost is not None:
            check_cost(cost, controller.horizon, controller.n_y, controller.n_u)
        self.controller = controller
        self.params = params
        self.guard = guard if guard is not None else Guard.disabled(controller.n_features,
                                                                    controller.n_u)
        self.warm_p = controller.initial_guess()
        self.phase = jnp.int32(0)  # the aligned blocks' phase (InputProfile.aligned)
        self.trust = None  # the consistency guard's state, from the first call's dtype
        self.cost = cost
        self.last_good_u = None
        self.last = None
        self._key = _raw_key(key)
        self._decide = jax.jit(self._step)
        self._score = None if cost is None else jax.jit(cost)
        self._worker = _DecisionWorker(self, core, spin_s) if isolate else None
        self.spin_s = spin_s if self._worker is None else self._worker.spin_s

    @property
    def key(self) -> jax.Array:
        """The controller's own raw key, advanced at every decision without a ``key``."""
        return self._key

    def _step(self, params, guard, y_past, u_past, x, warm_p, last_good_u, trust, phase,
              own_key, key, use_key, realised):
        """One call's device work in one executable: the key, the decision, the guard, and
        everything the caller reads packed into one vector (one transfer back)."""
        # The controller's own key stream advances only on the calls that use it.
        advanced, split = jax.random.split(own_key)
        key = jnp.where(use_key, key, split)
        own_key = jnp.where(use_key, own_key, advanced)
        plan, decision, guarded = receding_horizon_step(
            self.controller, params, guard, PlanState(warm_p, last_good_u, trust, phase),
            Observation(y_past, u_past, x), key, realised)
        dtype = y_past.dtype
        report = jnp.concatenate([guarded.u.astype(dtype), jnp.stack([
            decision.predicted_cost.astype(dtype), decision.n_evals.astype(dtype),
            guarded.drift.astype(dtype), guarded.distrusted.astype(dtype),
            plan.trust.radius.astype(dtype)])])
        return plan.warm_p, guarded.last_good_u, plan.trust, plan.phase, own_key, report

    def _checked(self, y_past, u_past):
        c = self.controller
        y_past = as_signal(y_past, "y_past")
        u_past = as_signal(u_past, "u_past")
        expected = {"y_past": (c.horizon, c.n_y), "u_past": (c.horizon, c.n_u)}
        for name, arr in (("y_past", y_past), ("u_past", u_past)):
            if arr.shape != expected[name]:
                raise ValueError(f"{name} must have shape {expected[name]}; got {arr.shape}")
        return y_past, u_past

    def __call__(self, y_past, u_past, key=None, x=None):
        """One decision; ``key`` overrides the controller's own key stream for this call;
        ``x``: the plant state, for a controller that decides on it."""
        y_past, u_past = self._checked(y_past, u_past)
        if x is not None:
            if self._worker is not None:
                raise ValueError("x: an isolated LiveController does not carry the state; "
                                 "use isolate=False")
            x = as_signal(x, "x").reshape(-1)
        realised = (jnp.nan if self._score is None
                    else float(self._score(jnp.asarray(y_past), jnp.asarray(u_past))))
        if self._worker is not None:
            report = self._worker.decide(y_past, u_past, key, realised)
        else:
            report = self._report_here(y_past, u_past, key, realised, x)
        n_u = self.controller.n_u
        self.last = {"predicted_cost": float(report[n_u]), "n_evals": int(report[n_u + 1]),
                     "drift": float(report[n_u + 2]), "guarded": bool(report[n_u + 3]),
                     "trust_radius": float(report[n_u + 4])}
        return report[:n_u]

    def _report_here(self, y_past, u_past, key, realised, x=None) -> np.ndarray:
        """One decision in this process: its packed report ``(n_u + 5,)`` (see ``_step``)."""
        if self.trust is None:  # the first call: state in the measurements' dtype
            self.trust = initial_trust(self.controller.horizon, y_past.dtype)
            self.last_good_u = jnp.asarray(u_past[-1])
            self.warm_p = jnp.asarray(self.warm_p, y_past.dtype)
            self._override = jnp.zeros_like(self._key)
        use_key = key is not None
        (self.warm_p, self.last_good_u, self.trust, self.phase, self._key,
         report) = self._decide(
            self.params, self.guard, y_past, u_past, x, self.warm_p, self.last_good_u,
            self.trust,
            self.phase,
            self._key, _raw_key(key) if use_key else self._override, use_key,
            np.asarray(realised, y_past.dtype))
        return np.asarray(report)

    def close(self) -> None:
        """Stop the isolated worker (nothing to do in-process)."""
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _raw_key(key):
    """A ``jax.random`` key as its raw ``uint32`` data (typed keys unwrapped)."""
    key = jnp.asarray(key)
    return jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key


class _DecisionWorker:
    """A process that runs one in-process [`LiveController`][jaxmpc.live.LiveController], pinned to one core.

    A plain ``python -c`` subprocess over a socket pair (not ``multiprocessing``'s spawn,
    which would re-import the caller's main script)."""

    def __init__(self, live: LiveController, core: int | None, spin_s: float):
        import os
        import socket
        import subprocess
        import sys
        import tempfile
        from multiprocessing.connection import Connection

        from jaxmpc.persistence import save_controller

        allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        if not allowed:
            raise ValueError("isolate=True pins a worker to a core, which needs Linux "
                             "(os.sched_setaffinity)")
        core = allowed[-1] if core is None else core
        if core not in allowed:
            raise ValueError(f"core must be one of the cores this process may use {allowed}; "
                             f"got {core!r}")
        self._folder = tempfile.TemporaryDirectory(prefix="jaxmpc-live-")
        path = os.path.join(self._folder.name, "controller.npz")
        save_controller(path, live.controller, live.params)
        ours, theirs = socket.socketpair()
        self._process = subprocess.Popen(
            [sys.executable, "-c", "import sys; from jaxmpc.live import _serve; "
             "_serve(int(sys.argv[1]))", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),))
        theirs.close()
        self._socket = ours
        self._conn = Connection(os.dup(ours.fileno()))
        # Polling on a core the other side needs would take the core from it: with one core
        # to share, both sides sleep in blocking reads.
        self.spin_s = spin_s if len(allowed) > 1 else 0.0
        self._no_key = np.zeros_like(np.asarray(live.key, np.uint32))
        self._conn.send((path, jax.tree_util.tree_map(np.asarray, live.guard),
                         np.asarray(live.key), core, bool(jax.config.jax_enable_x64),
                         self.spin_s))
        status = self._conn.recv()
        if status != "ready":
            self.close()
            raise RuntimeError(f"the isolated decision worker failed to start: {status}")

    def decide(self, y_past, u_past, key, realised) -> np.ndarray:
        """The worker's packed report for one decision (``LiveController._step``)."""
        use_key = key is not None
        key = np.asarray(_raw_key(key), np.uint32) if use_key else self._no_key
        if key.shape != self._no_key.shape:
            raise ValueError(f"key must be a key of the controller's kind, raw shape "
                             f"{self._no_key.shape}; got {key.shape}")
        self._conn.send_bytes(_pack_request(y_past, u_past, key, use_key, realised))
        reply = _receive(self._conn, self.spin_s)
        if reply[:1] == _FAILED:
            raise RuntimeError(f"the isolated decision worker failed: {reply[1:].decode()}")
        return np.frombuffer(reply[1:], dtype=np.dtype(reply[:1].decode()))

    def close(self) -> None:
        try:
            self._conn.send_bytes(b"")
        except (BrokenPipeError, OSError):
            pass
        try:
            self._process.wait(timeout=10)
        except Exception:
            self._process.kill()
        self._conn.close()
        self._socket.close()
        self._folder.cleanup()


def _receive(conn, spin_s: float) -> bytes:
    """``conn.recv_bytes()``, after busy-polling the pipe for up to ``spin_s`` seconds, so
    that a message arriving within ``spin_s`` does not pay the sleeping process's wake-up."""
    if spin_s > 0 and not conn.poll(0):
        deadline = time.perf_counter() + spin_s
        while not conn.poll(0) and time.perf_counter() < deadline:
            pass
    return conn.recv_bytes()


# A decision's messages are raw bytes, not pickles (pickling both ways costs about 20 us):
# the request is [use_key: 1 byte][realised: float64][key: uint32 ...][y_past, u_past: float64],
# the reply [dtype char][report] or [_FAILED][traceback].
_FAILED = b"!"


def _pack_request(y_past, u_past, key, use_key: bool, realised: float) -> bytes:
    return b"".join([bytes([use_key]), np.float64(realised).tobytes(), key.tobytes(),
                     np.ascontiguousarray(y_past, np.float64).tobytes(),
                     np.ascontiguousarray(u_past, np.float64).tobytes()])


def _unpack_request(message: bytes, key_size: int, y_shape, u_shape):
    """``(y_past, u_past, key or None, realised)`` from `_pack_request`'s bytes."""
    realised = float(np.frombuffer(message, np.float64, 1, offset=1)[0])
    key = np.frombuffer(message, np.uint32, key_size, offset=9)
    values = np.frombuffer(message, np.float64, offset=9 + 4 * key_size)
    n_y = int(np.prod(y_shape))
    y_past, u_past = values[:n_y].reshape(y_shape), values[n_y:].reshape(u_shape)
    return y_past, u_past, (key if message[0] else None), realised


def _serve(fd: int) -> None:
    """The worker's loop: pin, start JAX, load the controller, answer decisions."""
    import os
    import traceback
    from multiprocessing.connection import Connection

    conn = Connection(fd)
    path, guard, key, core, x64, spin_s = conn.recv()
    os.sched_setaffinity(0, {core})  # before the first JAX computation sizes XLA's pool
    try:
        jax.config.update("jax_enable_x64", x64)
        from jaxmpc.persistence import load_controller

        controller, params = load_controller(path)
        guard = jax.tree_util.tree_map(jnp.asarray, guard)
        live = LiveController(controller, params, jnp.asarray(key), guard)
        key_size = int(np.asarray(live.key).size)
        horizon = controller.horizon
        shapes = ((horizon, controller.n_y), (horizon, controller.n_u))
        conn.send("ready")
    except Exception:
        conn.send(traceback.format_exc())
        return
    while True:
        try:
            request = _receive(conn, spin_s)
        except EOFError:
            return
        if not request:  # the caller's close()
            return
        try:
            y_past, u_past, key, realised = _unpack_request(request, key_size, *shapes)
            report = live._report_here(y_past, u_past,
                                       None if key is None else jnp.asarray(key), realised)
            conn.send_bytes(report.dtype.char.encode() + report.tobytes())
        except Exception:
            conn.send_bytes(_FAILED + traceback.format_exc().encode())
