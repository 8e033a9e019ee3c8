"""The README's headline numbers, checked end to end (slow: ``python -m pytest -m slow``; CI
runs them after the default suite). Thresholds sit just under what was measured; each test
records its figures, printed in the run's "headline figures" summary."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxmpc.config import load_config
from jaxmpc.experiment import run_experiment
from jaxmpc.pipeline import enable_x64, train

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_runs.json").read_text())
STEADY = 0.0846  # the CSTR's steady optimum (docs/cstr.md)

pytestmark = pytest.mark.slow


def run_config(name, tmp_path, **changes):
    # A built-in setting, or one of the surrogate comparison's override files.
    surrogate_study = ROOT / "studies" / "surrogates" / f"{name}.toml"
    config = load_config(surrogate_study if surrogate_study.is_file() else name)
    for parameter, value in changes.items():
        config = config.with_value(parameter, value)
    return run_experiment(config, tmp_path / name, progress=False, plots=False)


def window(metrics, key):
    values = [row[key] for row in metrics["per_state"]]
    return float(np.mean(values)), float(np.min(values))


@pytest.mark.parametrize("name", ["paper_dof2", "paper_dof4"])
def test_paper_configs_reach_the_steady_optimum_bit_for_bit_as_stored(name, tmp_path,
                                                                      headline):
    metrics = run_config(name, tmp_path)
    mean, worst = window(metrics, "mean_y_6_10")
    headline(f"mean y [6,10] {mean:.4f} ({mean / STEADY:.3f}), worst {worst:.4f} "
             f"({worst / STEADY:.3f})")
    # The stored runs of the shipped settings (tests/data/reference_runs.json's note).
    for row, want in zip(metrics["per_state"], REFERENCE[name]):
        for key in want:
            assert row[key] == pytest.approx(want[key], rel=1e-12, abs=0)
    assert mean >= 0.975 * STEADY and worst >= 0.94 * STEADY


def test_mlp_dof4_stays_near_the_steady_optimum(tmp_path, headline):
    # Under the time-block split (config format 2) the MLP learns from two thirds of the
    # record; the forest of paper_dof4 keeps the paper's shuffled split, whose training rows
    # neighbour every test window, so the two no longer learn from the same data and the
    # forest's figure is reported beside it, not compared (it was 0.0845 against 0.0833 under
    # the shuffled split, 2026-12-18; 0.0817 under the time blocks).
    metrics = run_config("mlp_dof4", tmp_path)
    mean, worst = window(metrics, "mean_y_6_10")
    forest = float(np.mean([row["mean_y_6_10"] for row in REFERENCE["paper_dof4"]]))
    headline(f"mean y [6,10] {mean:.4f} ({mean / STEADY:.3f}), worst {worst:.4f} "
             f"({worst / STEADY:.3f}); paper_dof4 (shuffled split) {forest:.4f}")
    assert mean >= 0.955 * STEADY and worst >= 0.88 * STEADY


def test_mlp_wide_stays_near_the_steady_optimum(tmp_path, headline):
    # Measured 0.0846 / worst 0.0830 with the honest fit and its three rounds on 9 check
    # runs (docs/results/configs/mlp_wide.json, 2026-12-24; one fit under the time-block
    # split: 0.0821 / 0.0777): thresholds just under. Its distribution over six data seeds is
    # docs/results/mlp_wide_confirm_study.json.
    metrics = run_config("mlp_wide", tmp_path)
    mean, worst = window(metrics, "mean_y_6_10")
    headline(f"mean y [6,10] {mean:.4f} ({mean / STEADY:.3f}), worst {worst:.4f} "
             f"({worst / STEADY:.3f}); {metrics['data']['plant_samples']:,} plant samples")
    assert metrics["data"]["plant_samples"] == 68_000
    assert mean >= 0.99 * STEADY and worst >= 0.97 * STEADY


FIRST_STEP = ROOT / "studies" / "beyond_steady" / "beyond_steady.toml"  # the study's first setting


def test_beyond_steady_beats_the_steady_optimum_at_10_and_20_time_units(tmp_path, headline):
    # The first setting of the beyond-steady investigation (no iterative rounds).
    enable_x64()
    config = load_config(FIRST_STEP)
    trained = train(config)
    data, fitted = trained.data, trained.fitted
    short = run_experiment(trained.setup, tmp_path / "short", False, False, data, fitted)
    long = run_experiment(config.with_value("closed_loop.t_final", 20.0), tmp_path / "long",
                          False, False, data, fitted)
    mean, worst = window(short, "mean_y_6_10")
    long_mean, long_worst = window(long, "mean_y_10_20")
    headline(f"mean y [6,10] {mean:.4f} (worst {worst:.4f}); 20 time units, [10,20] "
             f"{long_mean:.4f} (worst {long_worst:.4f})")
    assert mean >= 0.093 and worst >= 0.95 * STEADY
    assert long_mean >= 0.093


def test_perfect_model_free_reference_nearly_reaches_the_periodic_optimum(tmp_path, headline):
    sys.path.insert(0, str(ROOT / "examples"))
    import reference_controller

    summary = reference_controller.run(["free"], tmp_path, 10.0, progress=False)["free"]
    mean = summary["average"]["mean_y_6_10"]
    headline(f"mean y [6,10] {mean:.4f} ({mean / 0.0970:.3f} of the periodic optimum), "
             f"{summary['run_s_including_compile']:.0f} s")
    assert mean >= 0.095


def test_chemostat_siso_matches_the_best_constant_input(tmp_path, headline):
    sys.path.insert(0, str(ROOT / "examples"))
    import chemostat

    summary = chemostat.run_case("siso", tmp_path, progress=False)
    headline(f"closed loop {summary['closed_loop_mean_value']:.4f} vs best constant input "
             f"{summary['best_constant_value']:.4f}: ratio "
             f"{summary['ratio_to_best_constant']:.4f}")
    assert summary["ratio_to_best_constant"] >= 0.99


def test_one_seed_of_the_beyond_steady_study_meets_the_per_seed_target(tmp_path, headline):
    # The study of the investigation's first setting, data seed 0 only, as it was: 29
    # states (9 reference + 20 random) x 30 time units. The target per seed: long-run
    # mean over [10, 30] >= 0.093, no scenario below 0.95 x 0.0846, none collapsed.
    from jaxmpc.study import run_study

    config = load_config(FIRST_STEP)
    config = config.with_value("study.data_seeds", [0]).with_value("study.variants",
                                                                   {"shipped": {}})
    summary = run_study(config, tmp_path, progress=False, plots=False)
    seed = summary["variants"]["shipped"]["seeds"][0]
    mean, worst = seed["mean"]["mean_y_10_30"], seed["worst"]["mean_y_10_30"]
    headline(f"seed 0, 29 states: mean y [10,30] {mean:.4f}, worst {worst:.4f}, "
             f"collapsed {seed['n_collapsed']}, plant samples {seed['plant_samples']:,}")
    assert mean >= 0.093 and worst >= 0.95 * STEADY and seed["n_collapsed"] == 0
    assert seed["plant_samples"] <= 100_000


def test_the_switch_margin_setting_meets_the_per_seed_target_on_a_fresh_seed(tmp_path, headline):
    # configs/beyond_steady.toml (the switch-margin setting, the time-block split since config
    # format 2) on data seed 7 of its [study] (fresh seeds, never used to choose among
    # beyond_steady.toml's variants; seed 7 was the slow test of the settings before it,
    # chosen before they ran): 29 states x 30 time units, the 7 guarded rounds that learn from
    # the check runs included. The per-seed target: long-run mean over [10, 30] >=
    # 0.093, no scenario below 0.95 x 0.0846, none collapsed, at most 100,000 plant samples.
    # Seed 7 measured 0.0936 (worst 0.0933) under the time blocks, 0.0966 under the shuffled
    # split (docs/results/beyond_steady_time_blocks_study.json, ..._switch_margin_study.json),
    # 0.0945 with the faster seed (Tsit5, 20-epoch refits, the members side by side:
    # benchmarks/seed.json, benchmarks/study_workers.json).
    from jaxmpc.study import run_study

    config = load_config(ROOT / "configs" / "beyond_steady.toml")
    variant = next(iter(config.study.variants))  # the config itself
    config = config.with_value("study.data_seeds", [7])
    summary = run_study(config, tmp_path, progress=False, plots=False)
    run = summary["variants"][variant]["seeds"][0]
    mean, worst = run["mean"]["mean_y_10_30"], run["worst"]["mean_y_10_30"]
    headline(f"switch margin, fresh data seed 7, 29 states: mean y [10,30] "
             f"{mean:.4f} ({mean / STEADY:.3f}), worst {worst:.4f} ({worst / STEADY:.3f}), "
             f"collapsed {run['n_collapsed']}, plant samples {run['plant_samples']:,}, rounds "
             f"kept {sum(r['kept'] for r in run['rounds'])} of {len(run['rounds'])}")
    assert mean >= 0.093 and worst >= 0.95 * STEADY and run["n_collapsed"] == 0
    assert run["plant_samples"] <= 100_000
