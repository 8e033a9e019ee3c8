"""Examples are importable and run tiny (evosax-style)."""

import importlib.util
import json
import re
import sys

import numpy as np
import pytest
from pathlib import Path

from jaxmpc.config import load_config

ROOT = Path(__file__).resolve().parent.parent

TINY = {
    "plant": {"options": {"integrator": "tsit5"}},
    "excitation": {"n_samples": 2500, "max_duration": 20},
    "features": {"horizon": 20},
    "controller": {"profile": {"knots": [0, 4]},
                   "search": {"n_iterations": 4, "n_starts": 2, "gradient_steps": 5}},
    "closed_loop": {"t_final": 1.0, "initial_states": [[0.05, 0.05, 0.1], [0.5, 0.0, 0.3]]},
}


def load_example(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up while the file executes
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_compare_surrogates_runs_tiny(tmp_path):
    compare = load_example("compare_surrogates")
    forest = load_config(ROOT / "configs" / "paper_dof2.toml")
    mlp = load_config(ROOT / "configs" / "mlp_dof2.toml")
    overrides = dict(TINY)
    results = compare.run(
        [compare._override(forest, {"surrogate": {"forest": {"n_estimators": 4,
                                                             "max_leaf_nodes": 50}}}),
         compare._override(mlp, {"surrogate": {"mlp": {"max_epochs": 3, "n_members": 2,
                                                       "batch_size": 64}}})],
        tmp_path, overrides=overrides, progress=False)
    assert [m["settings"]["surrogate"]["kind"] for m in results] == ["forest", "mlp"]
    table = (tmp_path / "comparison.md").read_text()
    assert "paper_dof2" in table and "mlp_dof2" in table and "evals / step" in table
    assert (tmp_path / "comparison.png").stat().st_size > 1000
    assert len(json.loads((tmp_path / "comparison.json").read_text())) == 2


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_chemostat_example_runs_tiny_for_both_cases(tmp_path):
    chemostat = load_example("chemostat")
    tiny = {"excitation.n_samples": 3000, "features.horizon": 20,
            "controller.search.n_iterations": 5, "surrogate.forest.n_estimators": 5,
            "surrogate.forest.max_leaf_nodes": 50, "closed_loop.t_final": 6.0,
            "closed_loop.windows": [[3.0, 6.0]]}
    for case in ("siso", "mimo"):
        summary = chemostat.run_case(case, tmp_path, tiny, grid_points=5, progress=False)
        assert len(summary["closed_loop_value"]) == 6 and summary["plant_status"] == [0] * 6
        assert summary["window"] == [3.0, 6.0]
        assert summary["ratio_to_best_constant"] > 0.3
        run = np.load(tmp_path / case / "closed_loop.npz")
        y, u = run["y"][:, 30:60], run["u"][:, 30:60]  # [3, 6] at tau = 0.1
        if case == "siso":  # the score is the productivity D X, recomputed here in NumPy
            np.testing.assert_allclose(summary["closed_loop_value"],
                                       (u[..., 0] * y[..., 0]).mean(axis=1), rtol=1e-12)
        assert len(summary["best_constant_input"]) == (1 if case == "siso" else 2)
        assert (tmp_path / f"{case}.png").stat().st_size > 1000
        assert (tmp_path / case / "metrics.json").exists()
        assert "best constant input" in (tmp_path / f"{case}.md").read_text()


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_chemostat_example_over_data_seeds_sets_every_seed_site_and_searches_once(
        tmp_path, monkeypatch):
    from jaxmpc.study import data_seed_overrides

    chemostat = load_example("chemostat")
    tiny = {"excitation.n_samples": 3000, "features.horizon": 20,
            "controller.search.n_iterations": 5, "surrogate.forest.n_estimators": 5,
            "surrogate.forest.max_leaf_nodes": 50, "closed_loop.t_final": 6.0,
            "closed_loop.windows": [[3.0, 6.0]]}
    searches, search = [], chemostat.best_constant_input
    monkeypatch.setattr(chemostat, "best_constant_input",
                        lambda *a: searches.append(a) or search(*a))
    seeds = chemostat.run_seeds("siso", tmp_path, [1, 2], tiny, grid_points=5, progress=False)
    assert len(searches) == 1  # the grid depends on the states, searched once
    assert [row["data_seed"] for row in seeds["per_seed"]] == [1, 2]
    for row in seeds["per_seed"]:
        run = json.loads((tmp_path / f"seed_{row['data_seed']}" / "siso.json").read_text())
        assert run["config"]["excitation"]["seed"] == row["data_seed"]
        assert run["config"]["surrogate"]["forest"]["seed"] == row["data_seed"]
        assert row["ratio_to_best_constant"] == run["ratio_to_best_constant"]
        assert run["best_constant_value"] == seeds["best_constant_value"]
        assert row["rounds_kept"] == run["rounds_kept"] == []  # no [iterate] rounds here
    ratios = [row["ratio_to_best_constant"] for row in seeds["per_seed"]]
    assert ratios[0] != ratios[1]  # other data, another fit
    assert seeds["worst_seed_ratio"] == min(ratios)
    assert json.loads((tmp_path / "siso_seeds.json").read_text()) == seeds
    config = chemostat.case_config("siso")
    assert data_seed_overrides(config, 2)["iterate.seed"] == config.iterate.seed + 2000


@pytest.mark.parametrize("argv, message", [
    (["--set", "iterate.roundz=3"], "unknown key(s) ['roundz'] in [iterate]"),
    (["--case", "mimo", "--set", "iterate.rounds=-1"], "[iterate] rounds must be an integer >= 0"),
    (["--set", "rounds"], "--set 'rounds': expected section.key=value"),
])
def test_the_chemostat_example_refuses_a_bad_override_before_any_run(argv, message, tmp_path,
                                                                     monkeypatch, capsys):
    chemostat = load_example("chemostat")
    monkeypatch.setattr(chemostat, "run_case", lambda *a, **k: pytest.fail("a run started"))
    with pytest.raises(SystemExit) as refused:
        chemostat.main([*argv, "--out", str(tmp_path)])
    assert refused.value.code == 2 and message in capsys.readouterr().err


def test_the_chemostat_examples_overrides_reach_every_seeds_run(monkeypatch, tmp_path):
    chemostat = load_example("chemostat")
    calls = []
    monkeypatch.setattr(chemostat, "run_seeds",
                        lambda name, out, seeds, overrides: calls.append(overrides) or {})
    chemostat.main(["--case", "mimo", "--data-seeds", "4", "5", "--out", str(tmp_path),
                    "--set", "iterate.rounds=3", "--set", 'learning.deploy="all_rows"'])
    assert calls == [{"iterate.rounds": 3, "learning.deploy": "all_rows"}]


def test_grid_search_finds_the_analytic_best_steady_dilution_rate():
    # Long runs scored late: the best constant input is the best steady state, D* = 0.7818.
    chemostat = load_example("chemostat")
    from jaxmpc.pipeline import enable_x64, prepare

    enable_x64()
    setup = prepare(chemostat.case_config("siso", {"closed_loop.t_final": 150.0,
                                                   "closed_loop.windows": [[100.0, 150.0]]}))
    u_best, value, _ = chemostat.best_constant_input(setup, np.array([[2.0, 5.0]]), 171)
    assert abs(u_best[0] - 0.7818) <= 0.0026  # grid spacing 0.005
    assert value == pytest.approx(3.2087, abs=2e-3)


def test_chemostat_mimo_grid_search_respects_the_soft_biomass_limit():
    # With the penalty in the score, the best constant input keeps X near or under 6.
    chemostat = load_example("chemostat")
    from jaxmpc.pipeline import enable_x64, prepare

    enable_x64()
    setup = prepare(chemostat.case_config("mimo", {"closed_loop.t_final": 60.0,
                                                   "closed_loop.windows": [[30.0, 60.0]]}))
    u_best, value, violation = chemostat.best_constant_input(setup, np.array([[2.0, 5.0]]), 21)
    assert violation < 0.1 and value > 0
    free = prepare(chemostat.case_config("mimo", {"closed_loop.t_final": 60.0,
                                                  "closed_loop.windows": [[30.0, 60.0]],
                                                  "cost.bound_weight": 0.0}))
    _, _, violation_free = chemostat.best_constant_input(free, np.array([[2.0, 5.0]]), 21)
    assert violation_free > violation + 0.3  # without the penalty the best input exceeds X = 6


@pytest.mark.slow
def test_beyond_steady_example_runs_a_tiny_study_with_its_perfect_model_yardstick(tmp_path):
    from jaxmpc.config import config_from_dict
    from jaxmpc.model_controller import ModelControllerSettings
    from jaxmpc.optimisers import Search
    from jaxmpc.parameterisation import InputProfile

    example = load_example("beyond_steady")
    config = config_from_dict({
        "name": "best_tiny", "plant": {"name": "cstr", "options": {"integrator": "tsit5"}},
        "cost": {"options": {"alpha": 0.3}},
        "excitation": {"n_samples": 2500, "max_duration": 20, "bound_probability": 0.5},
        "features": {"horizon": 20, "n_moments": 2, "n_subwindows": 4},
        "surrogate": {"kind": "mlp", "mlp": {"widths": [8], "max_epochs": 3, "n_members": 2,
                                             "batch_size": 64}},
        "controller": {"profile": {"knots": [0, 5, 10, 15], "kind": "constant"},
                       "search": {"n_starts": 1, "solver": "gradient", "gradient_steps": 3}},
        "study": {"data_seeds": [0, 1], "n_random_states": 1, "spec_states": False,
                  "t_final": 1.6, "windows": [[0.4, 1.6], [0.8, 1.6]],
                  "variants": {"as is": {}, "support": {"surrogate.mlp.support_weight": 4.0}}}})
    reference = {"free": (ModelControllerSettings(
        InputProfile(20, tuple(range(20))), Search("gradient", n_starts=2, gradient_steps=2),
        cold_start=True), 0.3)}
    from jaxmpc.study import study

    def yardstick(config, states):
        return example.yardstick_run(config, states, tmp_path / "reference", reference)

    summary = study(config, tmp_path, yardstick_run=yardstick, progress=False)
    on_disk = json.loads((tmp_path / "study.json").read_text())
    assert on_disk == summary
    ref = summary["perfect_model"]["average"]["mean_y_0.8_1.6"]
    assert 0 < ref < 0.3
    for variant in summary["variants"].values():
        for seed in variant["seeds"]:
            assert seed["fraction_of_perfect_model"] == pytest.approx(
                seed["mean"]["mean_y_0.8_1.6"] / ref, rel=1e-12)
    assert (tmp_path / "study.png").stat().st_size > 1000
    # A rerun reuses the study's runs, and the yardstick of the earlier summary.
    again = study(config, tmp_path, yardstick_from=summary, progress=False)
    assert again == summary
    # Grown by a variant in a new folder, given the earlier summary for its variants and its
    # yardstick: both are reported as they were, and only the new variant runs.
    grown = config.with_value("study.variants", {**config.study.variants,
                                                 "wider": {"surrogate.mlp.widths": [10]}})
    more = study(grown, tmp_path / "grown", keep_from=summary, yardstick_from=summary,
                 progress=False)
    assert list(more["variants"]) == ["as is", "support", "wider"]
    assert all(more["variants"][name] == summary["variants"][name]
               for name in ("as is", "support"))
    assert more["perfect_model"] == summary["perfect_model"]
    assert sorted(p.name for p in (tmp_path / "grown").iterdir() if p.is_dir()) == ["wider"]




def test_chemostat_operating_points_classify_a_loop_by_its_long_run_dilution_rate():
    """A loop held at the best constant dilution rate from its steady state is the best
    constant input itself; held below or above it, it falls short and says which way."""
    from jaxmpc.plants.chemostat import ChemostatParameters

    points = load_example("chemostat_operating_points")
    parameters = ChemostatParameters(mu_max=1.0, k_s=0.5, yield_=0.5, feed=10.0, d_lo=0.05,
                                     d_hi=0.95)
    best = parameters.best_constant_dilution()

    def held(d):  # the steady biomass at dilution rate d, held for 100 samples
        x = parameters.yield_ * (parameters.feed - parameters.steady_substrate(d))
        return np.full(100, d), np.full(100, x)

    at_best = points.operating_point(*held(best), parameters, 20, 100)
    assert at_best["fraction"] == pytest.approx(1.0, abs=1e-12)
    assert at_best["regime"] == "within 0.98" and at_best["at_upper_edge"] == 0.0
    low = points.operating_point(*held(0.6 * best), parameters, 20, 100)
    assert low["regime"] == "under-diluted" and low["fraction"] < 0.98
    assert low["dilution_of_best"] == pytest.approx(0.6)
    high = points.operating_point(*held(parameters.d_hi), parameters, 20, 100)
    assert high["regime"] == "over-diluted" and high["at_upper_edge"] == 1.0
    # At D* but with too little biomass: the loss is the approach, not the operating point.
    u, y = held(best)
    assert points.operating_point(u, 0.9 * y, parameters, 20, 100)["regime"] == "at D*"
