"""Examples are importable and run tiny (evosax-style)."""

import importlib.util
import json
from pathlib import Path

from jaxmpc.config import load_config

ROOT = Path(__file__).resolve().parent.parent

TINY = {
    "plant": {"integrator": "tsit5"},
    "excitation": {"n_samples": 2500, "max_duration": 20},
    "learning": {"horizon": 20},
    "controller": {"knots": [0, 4], "n_iterations": 4, "n_starts": 2, "gradient_steps": 5},
    "closed_loop": {"t_final": 1.0, "initial_states": [[0.05, 0.05, 0.1], [0.5, 0.0, 0.3]]},
}


def load_example(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_compare_surrogates_runs_tiny(tmp_path):
    compare = load_example("compare_surrogates")
    forest = load_config(ROOT / "configs" / "paper_dof2.toml")
    mlp = load_config(ROOT / "configs" / "mlp_dof2.toml")
    overrides = dict(TINY)
    results = compare.run(
        [compare._override(forest, {"surrogate": {"n_estimators": 4, "max_leaf_nodes": 50}}),
         compare._override(mlp, {"surrogate": {"max_epochs": 3, "n_members": 2,
                                               "batch_size": 64}})],
        tmp_path, overrides=overrides, progress=False)
    assert [m["config"]["surrogate"]["kind"] for m in results] == ["forest", "mlp"]
    table = (tmp_path / "comparison.md").read_text()
    assert "paper_dof2" in table and "mlp_dof2" in table and "evals / step" in table
    assert (tmp_path / "comparison.png").stat().st_size > 1000
    assert len(json.loads((tmp_path / "comparison.json").read_text())) == 2
