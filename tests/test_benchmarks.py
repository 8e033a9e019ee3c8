"""The benchmark suite runs end to end at tiny sizes and writes its artifact, whose tables
render (slow: ~3 min)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import flat_settings

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_benchmark_suite_quick_writes_every_section(tmp_path):
    from benchmarks.suite import SECTIONS, main

    results = main(["--quick", "--out", str(tmp_path)])
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert set(SECTIONS) <= set(on_disk) and on_disk["quick"] is True
    from reports.speed import suite_results

    table = suite_results(on_disk)  # the tables of benchmarks/results.md
    for heading in ("One cost evaluation", "One MPC decision", "Batched closed loop",
                    "number of initial states", "horizon N"):
        assert heading in table
    assert all(r["speedup"] > 1 for r in results["closed_loop"])
    assert [r["chunk"] for r in results["states"] if r["states"] == 4] == [2, 2]


@pytest.mark.slow  # a pinned subprocess: in the slow suite, to keep the default one under 10 min
def test_pinned_latency_process_makes_the_same_decision(tmp_path):
    """benchmarks.latency reloads a saved controller in a process pinned to one core and
    times it; its decision must be the one made here."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from benchmarks.suite import one_core_latency
    from jaxmpc.controller import make_controller
    from jaxmpc.persistence import save_controller
    from jaxmpc.surrogates.forest import fit_forest, forest_predict, forest_to_jax

    rng = np.random.default_rng(0)
    features = rng.uniform(-1, 1, (300, 6))
    model = fit_forest(features, (features ** 2).sum(1), n_estimators=5, max_leaf_nodes=20)
    settings = flat_settings(horizon=10, knots=(0, 5), n_moments=2, n_iterations=5)
    controller = make_controller(settings, forest_predict, [-1.0], [1.0], 1)
    params = forest_to_jax(model)
    save_controller(tmp_path / "c.npz", controller, params)
    y_past, u_past = rng.uniform(-1, 1, (10, 1)), rng.uniform(-1, 1, (10, 1))
    np.savez(tmp_path / "inputs.npz", y_past=y_past, u_past=u_past)
    pinned = one_core_latency([f"c={tmp_path / 'c.npz'}"], tmp_path / "inputs.npz", repeats=3)
    here = controller.decide(params, jnp.asarray(y_past), jnp.asarray(u_past),
                             controller.initial_guess(), jax.random.PRNGKey(0))
    assert pinned["c"]["ms"] > 0
    np.testing.assert_array_equal(pinned["c"]["u"], np.asarray(here.u))


@pytest.mark.slow
def test_fair_baseline_quick_counts_both_stacks_evaluations(tmp_path):
    from benchmarks.baseline import main

    results = main(["--quick", "--rounds", "2", "--states", "1", "--steps", "2", "1",
                    "--sizes", "3", "--out", str(tmp_path)])
    on_disk = json.loads((tmp_path / "baseline_quick.json").read_text())
    assert on_disk["rows"] == results["rows"] and len(results["rows"]) == 3
    for row in results["rows"]:
        for stack in ("baseline", "jaxmpc"):
            assert len(row[stack]["wall_s_per_decision"]) == 2  # one per alternated round
            assert row[stack]["evals_per_decision"] > 0
        # jaxmpc's Torczon makes a fixed budget per decision: 123 for setting A (1 x 30).
        if row["setting"] == "A" and row["trees"]:
            assert row["jaxmpc"]["evals_per_decision"] == 123


@pytest.mark.slow
def test_device_check_runs_on_the_cpu_alone(tmp_path):
    from benchmarks.device_check import main

    results = main(["--out", str(tmp_path), "--sizes", "3", "--chunk", "2", "--samples",
                    "2500", "--quick"])
    for path in ("forest", "mlp"):
        assert results["paths"][path]["agreement"]["same_decisions"]  # CPU against CPU
        assert [r["states"] for r in results["paths"][path]["scaling"]] == [3]
    assert json.loads((tmp_path / "device_check.json").read_text()) == results


@pytest.mark.slow
def test_latency_table_quick_times_every_mode_on_the_same_windows(tmp_path):
    from benchmarks.latency import main

    out = main(["--quick", "--decisions", "40", "--out", str(tmp_path / "latency.json")])
    assert [r["mode"] for r in out["rows"]] == [
        "in-process", "isolated", "pinned by hand", "isolated, 10 ms apart",
        "pinned by hand, 10 ms apart"]
    assert all(r["n"] == 40 and 0 < r["p50_ms"] <= r["p95_ms"] <= r["p99_ms"]
               for r in out["rows"])
    assert json.loads((tmp_path / "latency.json").read_text()) == out


@pytest.mark.slow
def test_scale_quick_runs_each_path_in_its_own_process(tmp_path):
    from benchmarks.scale import main

    out = main(["--quick", "--out", str(tmp_path / "scale.json")])
    assert [(r["path"], r["states"], list(r["cases"])) for r in out["rows"]] == [
        ("mlp", 4, ["after"]), ("forest", 4, ["after"])]
    assert all(r["cases"]["after"]["run_s"] > 0 for r in out["rows"])
    assert json.loads((tmp_path / "scale.json").read_text()) == out


@pytest.mark.slow
def test_profile_quick_breaks_the_closed_loop_down(tmp_path):
    from benchmarks.profile import main

    main(["--quick", "--states", "3", "--repeats", "1", "--paths", "mlp",
          "--variants", "kvaerno5,auto", "--out", str(tmp_path / "profile.json")])
    rows = json.loads((tmp_path / "profile.json").read_text())["rows"]
    assert [r["variant_name"] for r in rows] == ["kvaerno5", "auto"]
    for row in rows:
        assert set(row["parts_s"]) == {"surrogate evaluations", "plant", "search bookkeeping",
                                       "features", "diagnostics", "host transfers",
                                       "loop machinery"}
        assert sum(row["parts_s"].values()) == pytest.approx(row["total_s"])
        # Torczon + gradient on 2 knots: 3 + 30 x 4 simplex evaluations, then 31 gradients.
        assert row["evals_per_decision"] == 154 and row["states"] == 3


def test_split_benchmark_fits_one_record_under_each_split():
    from benchmarks.split import SPLITS, measure
    from jaxmpc.config import config_from_dict
    from test_experiment import TINY

    row = measure(config_from_dict(dict(TINY, learning={})), 3)
    assert row["data_seed"] == 3
    for split in SPLITS:
        assert row[split]["test_mae"] > 0 and row[split]["n_train"] > row[split]["n_test"] > 0
    # The shuffled split holds out a third of all windows; the time blocks lose the gaps too.
    assert row["time_blocks"]["n_train"] < row["shuffled_windows"]["n_train"]
    assert row["mae_ratio"] == row["time_blocks"]["test_mae"] / row["shuffled_windows"]["test_mae"]


def test_the_cli_startup_benchmark_times_every_command_on_both_sides(tmp_path):
    from benchmarks.cli_startup import COMMANDS, main

    root = Path(__file__).resolve().parent.parent
    bench = main(["--before-src", str(root), "--rounds", "1", "--out", str(tmp_path / "b.json")])
    assert set(bench["median_s"]["before"]) == set(bench["median_s"]["after"]) == set(COMMANDS)
    assert json.loads((tmp_path / "b.json").read_text())["seconds"] == bench["seconds"]


@pytest.mark.slow  # two fresh processes that compile what they time: in the slow suite
@pytest.mark.parametrize("module, calls, agreed", [
    ("rk4_check", {"first call", "second call"}, {"flagged": [2, 5]}),  # the unstable starts
    ("mlp_cold_fit", {"first fit", "second fit"}, {"same_weights": True}),
])
def test_the_timed_calls_benchmarks_time_both_calls_on_both_sides(tmp_path, module, calls,
                                                                  agreed):
    import importlib

    main = importlib.import_module(f"benchmarks.{module}").main
    root = Path(__file__).resolve().parent.parent
    bench = main(["--before-src", str(root), "--rounds", "1", "--out", str(tmp_path / "b.json")])
    for side in ("before", "after"):
        assert set(bench["seconds"][side]) == calls
        assert all(len(v) == 1 and v[0] > 0 for v in bench["seconds"][side].values())
    assert {k: bench[k] for k in agreed} == agreed
    assert json.loads((tmp_path / "b.json").read_text())["seconds"] == bench["seconds"]


def test_the_epoch_benchmark_times_one_fit_on_both_sides_and_counts_its_arithmetic(tmp_path):
    from benchmarks.epoch import main, training_flops

    # One step of one member of a 2 -> 3 -> 1 network on 4 rows: (2*3 + 3*1) multiply-adds a
    # row, a multiply and an add each, once forward and twice backward.
    assert training_flops(2, [3], 4) == 3 * 2 * 4 * (2 * 3 + 3 * 1)
    root = Path(__file__).resolve().parent.parent
    bench = main(["--before-src", str(root), "--rows", "3000", "--epochs", "1", "--rounds", "1",
                  "--fits", "1", "--out", str(tmp_path / "e.json")])
    assert bench["training_rows"] == 3000 - 450 and bench["steps_per_epoch"] == 2550 // 256
    for side in ("before", "after"):
        assert len(bench["seconds_per_epoch"][side]) == 1
        assert bench["gflops_per_s_per_device"][side] > 0
    # The same code on both sides fits the same numbers.
    assert bench["final_validation_loss"]["before"] == bench["final_validation_loss"]["after"]
    assert json.loads((tmp_path / "e.json").read_text())["seconds_per_epoch"] == bench[
        "seconds_per_epoch"]


def test_the_rematch_timing_times_each_methods_validation_winner_on_excitation_alone():
    """The rematch's timing runs the setting the protocol's rule chose from each grid whose
    evaluation file is written, at the main budget without rounds, and refuses a seed that
    is not a validation seed before any training."""
    from benchmarks import rematch_timing
    from reports.rematch import PROTOCOL, grid_runs, validation_winner

    chosen = rematch_timing.chosen_configs("chemostat")
    assert chosen, "the chemostat's evaluation files are written"
    for method, (variant, config) in chosen.items():
        assert variant == validation_winner(grid_runs("chemostat", method))
        assert config.method.name == method
        assert config.iterate.rounds == 0
        assert config.excitation.n_samples == PROTOCOL["plants"]["chemostat"]["main_budget"]
    with pytest.raises(SystemExit) as refused:
        rematch_timing.main(["--seed", str(PROTOCOL["evaluation"]["data_seeds"][0])])
    assert refused.value.code == 2
    recorded = json.loads((ROOT / "benchmarks/rematch_timing_chemostat.json").read_text())
    for method, row in recorded["methods"].items():  # the timed settings are the winners
        assert row["variant"] == chosen[method][0], method


def test_the_rematch_sizing_counts_the_decisions_of_a_validation_run():
    """The sizing's decisions of one validation run: the validation states over the study's
    time (as many as the timing's round on the same states) and the check runs of the first
    fit and of each round (their samples are the budget's rounds share, less the warm-ups);
    a seed that is not a validation seed is refused before any training."""
    from benchmarks import rematch_sizing
    from jaxmpc.pipeline import prepare
    from jaxmpc.study import seeded_config

    _, config, n_variants = rematch_sizing.grid_config("chemostat", "learned_dynamics")
    assert n_variants == rematch_sizing.PROTOCOL["methods"]["grid_size"]
    run = seeded_config(config, 1000)
    tau, horizon = prepare(run).plant.tau, run.features.horizon
    decisions = rematch_sizing.decisions_of_a_run(run, tau)
    timing = json.loads((ROOT / "benchmarks/rematch_timing_chemostat.json").read_text())
    assert decisions["states"] == timing["decisions_per_round"]
    check = run.iterate.check
    batches = 1 + run.iterate.rounds
    spec = rematch_sizing.PROTOCOL["plants"]["chemostat"]
    assert batches * check.n_runs * round(check.t_final / tau) == (
        spec["main_budget"] - run.excitation.n_samples)
    assert decisions["checks"] == batches * check.n_runs * (round(check.t_final / tau) - horizon)
    assert rematch_sizing.decisions_of_a_run(run.with_values({"iterate.rounds": 0}), tau)[
        "checks"] == 0
    with pytest.raises(SystemExit) as refused:
        rematch_sizing.main(["--seed", "100"])
    assert refused.value.code == 2


def test_the_rematch_sizings_timed_loop_makes_the_decisions_it_counts():
    """Each timed loop of the sizing runs the horizon's warm-up and then exactly ``k``
    decisions a scenario: a first version handed built scenarios to ``evaluate``, which then
    ran the config's whole time on both loop lengths and gave a negative cost a decision."""
    from benchmarks import rematch_sizing
    from jaxmpc.config import config_from_dict
    from jaxmpc.pipeline import train

    from test_experiment import TINY

    config = config_from_dict(TINY)
    trained = train(config)
    tau, horizon = trained.setup.plant.tau, config.features.horizon
    for k in (3, 6):
        seconds, scenarios = rematch_sizing.timed_loop(trained, config, horizon, k, tau)
        assert seconds > 0 and scenarios == len(config.closed_loop.initial_states)


def test_the_sides_of_a_before_and_after_benchmark_alternate_in_fresh_processes(tmp_path):
    """``benchmarks.sides.alternate``: each side's run is a fresh process on its own checkout,
    the sides alternate round by round, and a failed run is an error with its stderr."""
    from benchmarks.sides import alternate

    log = tmp_path / "order.txt"
    script = ("import json, os, sys\nopen(sys.argv[1], 'a').write(sys.argv[2] + '\\n')\n"
              "print(json.dumps({'path': os.environ['PYTHONPATH'], 'pid': os.getpid()}))")
    sides = {"before": tmp_path / "old", "after": ROOT}
    runs = alternate(sides, 2, script, lambda side: [str(log), side])
    assert log.read_text().split() == ["before", "after", "before", "after"]
    assert [r["path"] for r in runs["before"]] == [str(tmp_path / "old")] * 2
    assert len({r["pid"] for rows in runs.values() for r in rows}) == 4
    with pytest.raises(RuntimeError, match="before: .*boom"):
        alternate(sides, 1, "raise SystemExit('boom')", lambda side: [])
