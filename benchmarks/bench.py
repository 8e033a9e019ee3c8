"""What the benchmarks share: the machine's description, timing, sized configs, and the
suite's fitted settings (one learning record, one forest and one MLP per setting)."""

from __future__ import annotations

import os
import platform
import resource
import time
from pathlib import Path

import jax
import numpy as np

from jaxmpc.config import ExperimentConfig, config_from_dict, load_config
from jaxmpc.controller import make_controller
from jaxmpc.pipeline import prepare, train

ROOT = Path(__file__).resolve().parent.parent
SETTINGS = {"A": "paper_dof2", "B": "paper_dof4"}


def machine_description() -> str:
    """The machine line every benchmark artifact records (architecture, cores, JAX devices)."""
    return (f"{platform.machine()}, {os.cpu_count()} CPU cores, {jax.device_count()} JAX "
            f"device(s) ({jax.devices()[0].platform}), jax {jax.__version__}")


def fitted_setting_a(quick: bool = False, changes: dict | None = None, n_windows: int = 0,
                     rng: np.random.Generator | None = None):
    """Setting A (``configs/paper_dof2.toml`` with ``changes``; ``quick``: a 3,000-sample
    record and 5 trees) trained once, for the one-decision benchmarks. Returns ``(trained,
    windows)``: ``windows`` are ``n_windows`` ``(y_past: (N, n_y), u_past: (N, n_u))`` NumPy
    pairs drawn from the learning record with ``rng`` (default: a generator seeded 0)."""
    config = load_config(ROOT / "configs" / f"{SETTINGS['A']}.toml").with_values(changes or {})
    if quick:
        config = config.with_values({"excitation.n_samples": 3000,
                                     "surrogate.forest.n_estimators": 5})
    trained = train(config)
    data, horizon = trained.data, config.features.horizon
    rng = np.random.default_rng(0) if rng is None else rng
    starts = rng.integers(0, data.y.shape[0] - horizon - 1, size=n_windows)
    windows = [(np.asarray(data.y[s + 1:s + 1 + horizon]), np.asarray(data.u[s:s + horizon]))
               for s in starts]
    return trained, windows


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def median_time(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` (results blocked on) over ``repeats`` calls, after one."""
    jax.block_until_ready(fn())
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def with_sections(config: ExperimentConfig, **sections) -> ExperimentConfig:
    """``config`` with some keys of some sections (nested tables merged) replaced,
    validated."""
    def merge(base, extra):
        return {k: merge(base.get(k, {}), v) if isinstance(v, dict) and isinstance(
            base.get(k, {}), dict) else v for k, v in {**base, **extra}.items()}

    return config_from_dict(merge(config.to_dict(), sections), config.base_dir)


class Bench:
    """Shared state: one learning record, one forest and one MLP per setting."""

    def __init__(self, quick: bool):
        self.quick = quick
        self.configs = {s: self._sized(load_config(ROOT / "configs" / f"{name}.toml"))
                        for s, name in SETTINGS.items()}
        base = self.configs["A"]
        trained = train(base)
        self.setup, self.data, self.forest = trained.setup, trained.data, trained.fitted
        self.plant = self.setup.plant
        mlp_settings = dict(spread_weight=1.0, **({"max_epochs": 3, "n_members": 2}
                                                  if quick else {"max_epochs": 100}))
        mlp_config = config_from_dict({**base.to_dict(), "surrogate": {
            "kind": "mlp", "mlp": mlp_settings}}, base.base_dir)
        self.mlp = train(mlp_config, data=self.data).fitted
        self.n_steps = int(round(base.closed_loop.t_final / self.plant.tau))

    def _sized(self, config):
        if not self.quick:
            return config
        states = prepare(config).spec.initial_states
        return with_sections(
            config, excitation=dict(n_samples=3000, max_duration=20),
            features=dict(horizon=20),
            controller=dict(profile=dict(
                knots=[k // 5 for k in config.controller.profile.knots])),
            surrogate=dict(forest=dict(n_estimators=5, max_leaf_nodes=100)),
            closed_loop=dict(t_final=1.0, initial_states=[list(x) for x in states[:3]]))

    def controller(self, config: ExperimentConfig, fitted):
        return make_controller(config.controller, fitted.predict, self.plant.u_lo,
                               self.plant.u_hi, self.plant.n_y)

    def surrogates(self):
        return [("forest", self.forest), ("mlp", self.mlp)]
