import json
from pathlib import Path

import jax
import numpy as np
import pytest

from jaxmpc.cli import main
from jaxmpc.config import config_from_dict, load_config
from jaxmpc.experiment import prepare, run_experiment
from jaxmpc.live import LiveController
from jaxmpc.persistence import load_controller

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_runs.json").read_text())

TINY = {
    "name": "tiny",
    "plant": {"name": "cstr", "options": {"integrator": "tsit5"}},
    "excitation": {"n_samples": 2500, "max_duration": 20},
    "features": {"horizon": 20},
    "surrogate": {"kind": "forest", "forest": {"n_estimators": 4, "max_leaf_nodes": 100,
                                               "spread_weight": 1.0}},
    "controller": {"profile": {"knots": [0, 4]}, "search": {"n_iterations": 5}},
    "closed_loop": {"t_final": 1.2, "initial_states": [[0.05, 0.05, 0.1], [0.5, 0.0, 0.3]]},
}
TINY_MLP = dict(
    TINY, name="tiny_mlp",
    surrogate={"kind": "mlp", "mlp": {"widths": [8], "max_epochs": 3, "n_members": 2,
                                      "spread_weight": 0.5}},
    controller={"profile": {"knots": [0, 4]},
                "search": {"n_starts": 2, "n_iterations": 5, "solver": "torczon+gradient",
                           "gradient_steps": 3}})


def means(metrics):
    return [{k: v for k, v in row.items() if k.startswith("mean_y")}
            for row in metrics["per_state"]]


def test_tiny_experiment_writes_metrics_figures_and_controller(tmp_path):
    metrics = run_experiment(config_from_dict(TINY), tmp_path / "run", progress=False)
    out = tmp_path / "run"
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["initial_states"] == [[0.05, 0.05, 0.1], [0.5, 0.0, 0.3]]
    assert set(on_disk["references"]) == {"steady_opt", "periodic_opt"}
    assert {"test_mae", "test_r2"} <= set(on_disk["surrogate"])
    assert {"fit_s", "compile_s", "closed_loop_s"} <= set(on_disk["timing"])
    for name in ("learning_data.png", "fit.png", "closed_loop.png", "diagnostics.png"):
        assert (out / name).stat().st_size > 1000
    assert (out / "controller.npz").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries
    # Same config, same numbers (timings aside), and the file says the same.
    again = run_experiment(config_from_dict(TINY), tmp_path / "again", progress=False,
                           plots=False)
    for m in (metrics, again, on_disk):
        m.pop("timing")
    assert again == metrics == on_disk
    # examples/regimes.py reads the run back: a row per initial state, the run's own means.
    import importlib.util
    spec = importlib.util.spec_from_file_location("regimes", ROOT / "examples" / "regimes.py")
    regimes = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(regimes)
    key = next(k for k in on_disk["per_state"][0] if k.startswith("mean_y_"))
    read = regimes.read_regimes(out, [float(t) for t in key.split("_")[-2:]])
    assert [row["initial_state"] for row in read["per_state"]] == on_disk["initial_states"]
    assert [row["mean_y"] for row in read["per_state"]] == pytest.approx(
        [row[key] for row in on_disk["per_state"]], rel=1e-12)


@pytest.mark.parametrize("config", [TINY, TINY_MLP], ids=["forest", "mlp"])
def test_redesign_keeps_the_numbers_bit_for_bit(config, tmp_path):
    # tests/data/reference_runs.json holds the per-state means of the code before the
    # experiment layer was redesigned (commit 9e2440b), on the same tiny runs.
    metrics = run_experiment(config_from_dict(config), tmp_path, progress=False, plots=False)
    for got, want in zip(means(metrics), REFERENCE[config["name"]]):
        assert got.keys() == want.keys()
        for key in got:
            assert got[key] == pytest.approx(want[key], rel=1e-12, abs=0)


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_the_saved_controller_makes_the_runs_decisions(tmp_path):
    run_experiment(config_from_dict(TINY), tmp_path, progress=False, plots=False)
    controller, params = load_controller(tmp_path / "controller.npz")
    with np.load(tmp_path / "closed_loop.npz") as run:
        y, u = run["y"][0], run["u"][0]
    horizon = controller.settings.horizon
    live = LiveController(controller, params, jax.random.PRNGKey(0))
    # Replay the run's own search keys: scenario 0 of seed 1 (closed_loop_inputs' draw).
    keys = jax.random.split(jax.random.split(jax.random.PRNGKey(1), 4)[2], y.shape[0] - horizon)
    live.last_good_u = u[horizon - 1]
    for k in range(horizon, y.shape[0]):
        u_k = live(y[k - horizon + 1:k + 1], u[k - horizon:k], key=keys[k - horizon])
        np.testing.assert_allclose(u_k, u[k], rtol=0, atol=1e-12)


def test_a_user_plant_and_cost_from_a_file_run_through_the_cli(tmp_path):
    assert main(["new", str(tmp_path / "my_plant")]) == 0  # the user-plant template
    config = load_config(tmp_path / "my_plant" / "config.toml")
    data = config.to_dict()
    data["excitation"] = {"n_samples": 1500, "max_duration": 30}
    data["features"] = {"horizon": 10}
    data["surrogate"] = {"kind": "forest", "forest": {"n_estimators": 4, "max_leaf_nodes": 50}}
    data["closed_loop"] = {"t_final": 1.5}
    # Written next to the user's plant file: its factory paths are relative to the config.
    tiny = tmp_path / "my_plant" / "tiny_test_config.toml"
    lines = []
    for section, table in data.items():
        if section == "name":
            continue
        lines += _toml_table(section, table)
    tiny.write_text('name = "my_plant_tiny"\n' + "\n".join(lines) + "\n")
    try:
        assert main(["run", str(tiny), "--out", str(tmp_path / "out")]) == 0
    finally:
        tiny.unlink()
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["plant"] == "heated_tank"
    assert metrics["references"] == {} and metrics["fraction_of"] == {}
    assert metrics["n_scenarios"] == 3  # the spec's default initial states
    assert (tmp_path / "out" / "closed_loop.png").is_file()
    u = np.load(tmp_path / "out" / "closed_loop.npz")["u"]
    assert np.all((u >= 0.2) & (u <= 1.0))


def _toml_table(name, table):
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
    lines = [f"[{name}]"] + [f"{k} = {json.dumps(v)}" for k, v in scalars.items()]
    for k, v in table.items():
        if isinstance(v, dict):
            lines += _toml_table(f"{name}.{k}", v)
    return lines


def test_cli_reports_a_bad_config_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[plant]\nname = "cstr"\n[features]\nhorizonn = 3\n')
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "horizonn" in err and len(err.strip().splitlines()) == 1
    # Checked against the plant before any data: a state of the wrong length.
    late = tmp_path / "late.toml"
    late.write_text('[plant]\nname = "cstr"\n[closed_loop]\ninitial_states = [[0.1, 0.2]]\n')
    assert main(["run", str(late), "--out", str(tmp_path / "out")]) == 2
    assert "closed_loop.initial_states" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_checks_the_output_folder_first(tmp_path, capsys):
    config = tmp_path / "ok.toml"
    config.write_text('[plant]\nname = "cstr"\n')
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["run", str(config), "--out", str(blocker)]) == 2
    assert "is a file" in capsys.readouterr().err
    full = tmp_path / "full"
    full.mkdir()
    (full / "metrics.json").write_text("{}")
    assert main(["run", str(config), "--out", str(full)]) == 2
    assert "--force" in capsys.readouterr().err


def test_a_failed_run_leaves_no_complete_looking_output(tmp_path, monkeypatch):
    import jaxmpc.experiment as experiment

    def broken(*args, **kwargs):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(experiment, "_figures", broken)
    with pytest.raises(RuntimeError, match="figure failed"):
        run_experiment(config_from_dict(TINY), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_window_metrics_for_the_paper_horizon(tmp_path):
    config = dict(TINY, closed_loop=dict(TINY["closed_loop"], t_final=10.0,
                                         initial_states=[[0.1, 0.1, 0.15]]))
    metrics = run_experiment(config_from_dict(config), tmp_path, progress=False, plots=False)
    row = metrics["per_state"][0]
    assert {"mean_y_2_10", "mean_y_6_10"} <= set(row)
    # A tiny forest still runs the reactor near its steady optimum (0.0846), not collapsed.
    assert 0.07 < row["mean_y_6_10"] < 0.1


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_iterative_learning_adds_the_closed_loop_windows_and_refits():
    from jaxmpc.experiment import (closed_loop_windows, fit_surrogate, iterate_learning,
                                   make_experiment_controller, prepare_learning_data,
                                   run_closed_loop)
    from jaxmpc.costs import economic_cost
    from jaxmpc.learning_set import build_learning_set

    config = config_from_dict(dict(TINY, iterate={"rounds": 1, "n_states": 3, "t_final": 1.0}))
    setup = prepare(config)
    data = prepare_learning_data(setup, progress=False)
    fitted = fit_surrogate(data.learning_set, setup)
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    n_open_loop = data.learning_set.labels.size
    added = [r["windows_added"] for r in new_data.rounds]
    # 3 states x 50 samples (warm-up included), each giving 50 - 2 * 20 windows, per round.
    assert added == [3 * 10]
    assert new_data.learning_set.labels.size == n_open_loop + sum(added)
    np.testing.assert_array_equal(new_data.learning_set.features[:n_open_loop],
                                  data.learning_set.features)
    assert new_fit.params is not fitted.params
    # The added windows are exactly those of the recorded first-round closed loop.
    controller = make_experiment_controller(setup, fitted)
    result, _, _ = run_closed_loop(setup, controller, fitted.params,
                                   scenario_config=config.iterate.collection(0))
    first = build_learning_set(result.y[0], result.u[0], 20, economic_cost(0.0))
    np.testing.assert_allclose(closed_loop_windows(result, setup).features[:10], first.features)
    np.testing.assert_allclose(new_data.learning_set.labels[n_open_loop:n_open_loop + 10],
                               first.labels)
    info = new_data.info()
    assert [r["round"] for r in info["iterate_rounds"]] == [1]
    assert info["n_windows"] == n_open_loop + sum(added)


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_candidates_start_from_the_fit_whose_held_out_runs_are_best():
    from jaxmpc.experiment import (fit_surrogate, held_out_quality, learn_surrogate,
                                   make_experiment_controller, prepare_learning_data)

    iterate = {"rounds": 1, "n_states": 2, "t_final": 1.0, "keep_if_not_worse": True,
               "check_states": 2, "check_t_final": 1.5, "candidates": 3}
    config = config_from_dict(dict(TINY, iterate=iterate))
    setup = prepare(config)
    data = prepare_learning_data(setup, progress=False)
    new_data, new_fit = learn_surrogate(setup, data, progress=False)
    selection, round_1 = new_data.rounds
    # Each candidate is the config's fit with the surrogate seed seed + 1000 j, judged by the
    # same held-out runs on the plant; the best starts the rounds.
    qualities = []
    for j, judged in enumerate(selection["candidates"]):
        assert judged["seed"] == 1000 * j
        seeded = setup._replace(config=config.with_value("surrogate.forest.seed", 1000 * j))
        fitted = fit_surrogate(data.learning_set, seeded)
        controller = make_experiment_controller(setup, fitted)
        qualities.append(held_out_quality(setup, controller, fitted.params)[0])
    assert [c["held_out"] for c in selection["candidates"]] == qualities
    assert selection["chosen"] == int(np.argmax(qualities))
    assert round_1["held_out_before"] == max(qualities)
    # The check runs of all candidates are plant samples (3 x 2 states x 75), counted once.
    assert selection["plant_samples"] == 3 * 150
    assert round_1["plant_samples"] == 100 + 150
    assert new_data.info()["plant_samples"] == 2500 + 450 + 250


def test_candidates_need_the_held_out_check_and_a_seeded_surrogate():
    with pytest.raises(ValueError, match="keep_if_not_worse"):
        config_from_dict(dict(TINY, iterate={"candidates": 2}))
    with pytest.raises(ValueError, match="candidates"):
        config_from_dict(dict(TINY, iterate={"candidates": 0}))


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_guarded_iterative_learning_keeps_only_rounds_that_do_not_hurt_held_out_runs():
    from jaxmpc.experiment import (fit_surrogate, held_out_quality, iterate_learning,
                                   make_experiment_controller, prepare_learning_data)

    config = config_from_dict(dict(TINY, iterate={"rounds": 2, "n_states": 3, "t_final": 1.0,
                                                  "keep_if_not_worse": True,
                                                  "check_states": 2,
                                                  "check_t_final": 1.5}))
    setup = prepare(config)
    data = prepare_learning_data(setup, progress=False)
    fitted = fit_surrogate(data.learning_set, setup)
    controller = make_experiment_controller(setup, fitted)
    start = held_out_quality(setup, controller, fitted.params).quality
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    rounds = new_data.rounds
    assert rounds[0]["held_out_before"] == start
    quality = start
    for r in rounds:
        assert r["held_out_before"] == quality
        assert r["kept"] == (r["held_out_after"] >= r["held_out_before"])
        quality = r["held_out_after"] if r["kept"] else quality
    kept = sum(r["windows_added"] for r in rounds if r["kept"])
    assert new_data.learning_set.labels.size == data.learning_set.labels.size + kept
    if not any(r["kept"] for r in rounds):
        assert new_fit is fitted
    # The held-out quality of the returned fit is the last kept one.
    assert held_out_quality(setup, controller, new_fit.params)[0] == quality
    # Collection and check runs are plant samples: 3 x 50 per round, 2 x 75 per check
    # (the first check, before round 1, is counted in round 1).
    assert [r["plant_samples"] for r in rounds] == [150 + 150 + 150, 150 + 150]
    assert new_data.info()["plant_samples"] == 2500 + 450 + 300


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
@pytest.mark.parametrize("pool", [True, False])
def test_a_dropped_rounds_windows_feed_later_refits_only_when_pooled(pool, monkeypatch):
    import jaxmpc.experiment as experiment
    from jaxmpc.experiment import fit_surrogate, iterate_learning, prepare_learning_data

    iterate = {"rounds": 2, "n_states": 3, "t_final": 1.0, "keep_if_not_worse": True,
               "check_states": 2, "check_t_final": 1.5, "pool_dropped_windows": pool}
    setup = prepare(config_from_dict(dict(TINY, iterate=iterate)))
    data = prepare_learning_data(setup, progress=False)
    fitted = fit_surrogate(data.learning_set, setup)
    # The held-out check, scripted: the start, round 1 (worse: dropped), round 2 (kept).
    qualities = iter([0.5, 0.4, 0.6])
    monkeypatch.setattr(experiment, "held_out_quality", lambda *a, **k: experiment.HeldOutCheck(next(qualities), 150))
    fitted_on = []
    real_fit = experiment.fit_surrogate

    def recording_fit(learning_set, *args, **kwargs):
        fitted_on.append(learning_set.labels.size)
        return real_fit(learning_set, *args, **kwargs)

    monkeypatch.setattr(experiment, "fit_surrogate", recording_fit)
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    first, second = new_data.rounds
    assert (first["kept"], second["kept"]) == (False, True)
    n_open_loop, added = data.learning_set.labels.size, first["windows_added"]
    carried = added if pool else 0  # the dropped round's windows
    assert fitted_on == [n_open_loop + added, n_open_loop + carried + second["windows_added"]]
    assert [r["windows_pooled"] for r in new_data.rounds] == [n_open_loop + carried,
                                                             fitted_on[1]]
    # The returned learning set is the one the kept fit learned from.
    assert new_data.learning_set.labels.size == fitted_on[1]


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_rounds_learn_from_every_fits_check_runs(monkeypatch):
    import jaxmpc.experiment as experiment
    from jaxmpc.experiment import (fit_surrogate, iterate_learning, make_experiment_controller,
                                   prepare_learning_data)

    # No collection loops: each round learns from the check runs alone.
    iterate = {"rounds": 3, "n_states": 0, "keep_if_not_worse": True, "check_states": 2,
               "check_t_final": 1.5, "learn_from_checks": True}
    setup = prepare(config_from_dict(dict(TINY, iterate=iterate)))
    data = prepare_learning_data(setup, progress=False)
    fitted = fit_surrogate(data.learning_set, setup)
    first_check = experiment.held_out_quality(setup, make_experiment_controller(setup, fitted),
                                              fitted.params, keep_windows=True)
    # The real check runs, their verdicts scripted: the start, round 1 (kept), round 2
    # (dropped), round 3 (kept).
    qualities, real_check = iter([0.5, 0.6, 0.4, 0.7]), experiment.held_out_quality
    checked = []

    def scripted_check(*args, **kwargs):
        checked.append(real_check(*args, **kwargs))
        return checked[-1]._replace(quality=next(qualities))

    fitted_on = []
    real_fit = experiment.fit_surrogate

    def recording_fit(learning_set, *args, **kwargs):
        fitted_on.append(learning_set)
        return real_fit(learning_set, *args, **kwargs)

    monkeypatch.setattr(experiment, "held_out_quality", scripted_check)
    monkeypatch.setattr(experiment, "fit_surrogate", recording_fit)
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    assert [r["kept"] for r in new_data.rounds] == [True, False, True]
    n_open_loop = data.learning_set.labels.size
    # Round 1 learns from the first fit's check runs (the same windows as run here), round 2
    # from round 1's, round 3 from round 1's and the dropped round 2's: a dropped fit goes,
    # its check runs stay.
    c0, c1, c2, _ = (c.windows.labels.size for c in checked)
    assert c0 == first_check.windows.labels.size > 0
    np.testing.assert_array_equal(fitted_on[0].features[n_open_loop:],
                                  first_check.windows.features)
    assert [r["check_windows_added"] for r in new_data.rounds] == [c0, c1, c1 + c2]
    assert [r["windows_added"] for r in new_data.rounds] == [c0, c1, c1 + c2]
    assert [f.labels.size for f in fitted_on] == [n_open_loop + c0, n_open_loop + c0 + c1,
                                                  n_open_loop + c0 + c1 + c2]
    np.testing.assert_array_equal(fitted_on[2].features[-c2:], checked[2].windows.features)
    assert new_data.learning_set is fitted_on[2] and new_fit.params is not fitted.params
    # Only check runs used the plant: 2 states x 75 samples each time, the first check
    # counted in round 1.
    assert [r["plant_samples"] for r in new_data.rounds] == [150 + 150, 150, 150]
    assert new_data.rounds[0]["collection_mean_y"] is None


def test_learning_from_checks_needs_the_held_out_check():
    with pytest.raises(ValueError, match="learn_from_checks = true .* keep_if_not_worse"):
        config_from_dict(dict(TINY, iterate={"rounds": 1, "learn_from_checks": True}))
    with pytest.raises(ValueError, match="learn_from_checks must be true or false"):
        config_from_dict(dict(TINY, iterate={"rounds": 1, "keep_if_not_worse": True,
                                             "learn_from_checks": 1}))
    # No collection loops only where the check runs are learned from.
    with pytest.raises(ValueError, match="n_states must be an integer >= 1; got 0"):
        config_from_dict(dict(TINY, iterate={"rounds": 1, "n_states": 0}))
    config_from_dict(dict(TINY, iterate={"rounds": 1, "n_states": 0, "keep_if_not_worse": True,
                                         "learn_from_checks": True}))


def test_pooling_dropped_windows_needs_the_held_out_check():
    with pytest.raises(ValueError, match="pool_dropped_windows = true .* keep_if_not_worse"):
        config_from_dict(dict(TINY, iterate={"rounds": 1, "pool_dropped_windows": True}))
    with pytest.raises(ValueError, match="pool_dropped_windows must be true or false"):
        config_from_dict(dict(TINY, iterate={"rounds": 1, "keep_if_not_worse": True,
                                             "pool_dropped_windows": "yes"}))


@pytest.mark.slow  # end to end: in the slow suite, to keep the default one under 10 min
def test_warm_started_rounds_continue_from_the_kept_fit(monkeypatch):
    import jaxmpc.experiment as experiment
    from jaxmpc.experiment import fit_surrogate, iterate_learning, prepare_learning_data

    iterate = {"rounds": 3, "n_states": 2, "t_final": 1.0, "keep_if_not_worse": True,
               "check_states": 2, "check_t_final": 1.5, "warm_start": True}
    setup = prepare(config_from_dict(dict(TINY_MLP, iterate=iterate)))
    data = prepare_learning_data(setup, progress=False)
    fitted = fit_surrogate(data.learning_set, setup)
    # The held-out check, scripted: the start, round 1 (kept), round 2 (dropped), round 3.
    qualities = iter([0.5, 0.6, 0.4, 0.7])
    monkeypatch.setattr(experiment, "held_out_quality", lambda *a, **k: experiment.HeldOutCheck(next(qualities), 150))
    inits, refits = [], []
    real_fit = experiment.fit_surrogate

    def recording_fit(learning_set, setup, progress=False, init=None):
        inits.append(init)
        refits.append(real_fit(learning_set, setup, progress, init=init))
        return refits[-1]

    monkeypatch.setattr(experiment, "fit_surrogate", recording_fit)
    new_data, new_fit = iterate_learning(setup, data, fitted, progress=False)
    assert [r["kept"] for r in new_data.rounds] == [True, False, True]
    # Round 1 continues from the first fit; rounds 2 and 3 from round 1's (round 2 dropped).
    assert inits[0] is fitted.params
    assert inits[1] is refits[0].params and inits[2] is refits[0].params
    assert new_fit is refits[2]
    # A continued fit keeps the standardisation its weights were trained in.
    np.testing.assert_array_equal(new_fit.params.x_mean, fitted.params.x_mean)
    assert float(new_fit.params.y_std) == float(fitted.params.y_std)


def test_warm_start_needs_a_surrogate_that_can_be_refitted():
    iterate = {"rounds": 1, "warm_start": True}
    with pytest.raises(ValueError, match="iterate.warm_start .* 'forest' has no refit"):
        prepare(config_from_dict(dict(TINY, iterate=iterate)))
    prepare(config_from_dict(dict(TINY_MLP, iterate=iterate)))
    with pytest.raises(ValueError, match="warm_start must be true or false"):
        config_from_dict(dict(TINY_MLP, iterate={"rounds": 1, "warm_start": 1}))


def test_a_closed_loop_of_the_same_shapes_compiles_once_and_gives_the_fresh_numbers():
    # The check runs of iterative learning: the same controller on refitted parameters.
    import jaxmpc.experiment as experiment

    config = config_from_dict(TINY_MLP)
    setup = prepare(config)
    data = experiment.prepare_learning_data(setup, progress=False)
    first = experiment.fit_surrogate(data.learning_set, setup)
    other = experiment.fit_surrogate(data.learning_set, setup._replace(
        config=config.with_value("surrogate.mlp.seed", 5)))
    controller = experiment.make_experiment_controller(setup, first)
    experiment.run_closed_loop(setup, controller, first.params)
    cached, compile_s, _ = experiment.run_closed_loop(setup, controller, other.params)
    assert compile_s < 0.5  # no compilation: the cached executable
    experiment._COMPILED.clear()
    fresh, _, _ = experiment.run_closed_loop(setup, controller, other.params)
    for name in ("u", "y", "predicted_cost"):
        np.testing.assert_array_equal(getattr(cached, name), getattr(fresh, name))
