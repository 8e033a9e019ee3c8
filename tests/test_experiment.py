import json
from pathlib import Path

import pytest

from jaxmpc.cli import main
from jaxmpc.config import config_from_dict, load_config
from jaxmpc.experiment import run_experiment

TINY = {
    "name": "tiny",
    "plant": {"integrator": "tsit5"},
    "excitation": {"n_samples": 2500, "max_duration": 20},
    "learning": {"horizon": 20},
    "surrogate": {"n_estimators": 4, "max_leaf_nodes": 100},
    "controller": {"knots": [0, 4], "n_iterations": 5},
    "closed_loop": {"t_final": 1.2, "initial_states": [[0.05, 0.05, 0.1], [0.5, 0.0, 0.3]]},
}


def test_tiny_experiment_writes_metrics_and_figures(tmp_path):
    metrics = run_experiment(config_from_dict(TINY), tmp_path, progress=False)
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk["initial_states"] == [[0.05, 0.05, 0.1], [0.5, 0.0, 0.3]]
    for key in ("y_steady_opt", "surrogate", "timing", "per_state"):
        assert key in on_disk
    assert {"test_mae", "test_r2"} <= set(on_disk["surrogate"])
    assert {"fit_s", "compile_s", "closed_loop_s"} <= set(on_disk["timing"])
    for name in ("learning_data.png", "fit.png", "closed_loop.png"):
        assert (tmp_path / name).stat().st_size > 1000
    # Same config, same numbers (timings aside), and the file says the same.
    again = run_experiment(config_from_dict(TINY), tmp_path / "again", progress=False,
                           plots=False)
    on_disk_again = json.loads((tmp_path / "again" / "metrics.json").read_text())
    for m in (metrics, again, on_disk, on_disk_again):
        m.pop("timing")
    assert again == metrics
    assert on_disk_again == on_disk


def test_window_metrics_for_the_paper_horizon(tmp_path):
    config = dict(TINY, closed_loop=dict(TINY["closed_loop"], t_final=10.0,
                                         initial_states=[[0.1, 0.1, 0.15]]))
    metrics = run_experiment(config_from_dict(config), tmp_path, progress=False, plots=False)
    row = metrics["per_state"][0]
    assert {"mean_y_2_10", "mean_y_6_10"} <= set(row)
    assert 0.0 < row["mean_y_6_10"] < 0.2


def test_bad_initial_state_length_is_a_clear_error(tmp_path):
    config = dict(TINY, closed_loop={"initial_states": [[0.1, 0.2]]})
    with pytest.raises(ValueError, match="closed_loop.initial_states must have shape"):
        run_experiment(config_from_dict(config), tmp_path, progress=False)


def test_cli_reports_bad_config(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[learning]\nhorizonn = 3\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert "horizonn" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_dof2", "paper_dof4"])
def test_paper_configs_reach_the_steady_optimum(name, tmp_path):
    config = load_config(Path(__file__).resolve().parent.parent / "configs" / f"{name}.toml")
    metrics = run_experiment(config, tmp_path, progress=False, plots=False)
    means = [row["mean_y_6_10"] for row in metrics["per_state"]]
    assert sum(means) / len(means) >= 0.96 * 0.0846
    assert min(means) >= 0.93 * 0.0846


@pytest.mark.slow
def test_beyond_steady_config_beats_the_steady_optimum_from_data(tmp_path):
    # Issue 7's target: mean y over [6, 10] >= 0.090 on average over the 9 states, no state
    # below 0.95 of the steady optimum (about 10 minutes on 2 cores).
    config = load_config(Path(__file__).resolve().parent.parent / "configs"
                         / "beyond_steady.toml")
    metrics = run_experiment(config, tmp_path, progress=False, plots=False)
    means = [row["mean_y_6_10"] for row in metrics["per_state"]]
    assert sum(means) / len(means) >= 0.090
    assert min(means) >= 0.95 * 0.0846


def test_iterative_learning_adds_the_closed_loop_windows_and_refits(tmp_path):
    from jaxmpc.experiment import (closed_loop_windows, enable_x64, iterate_learning,
                                   make_plant, prepare_learning_data, fit_surrogate,
                                   run_closed_loop)
    from jaxmpc.controller import make_controller
    from jaxmpc.learning_set import build_learning_set
    from jaxmpc.costs import economic_cost
    import dataclasses
    import numpy as np

    enable_x64()
    config = config_from_dict(dict(TINY, iterate={"rounds": 1, "n_states": 3, "t_final": 1.0}))
    plant = make_plant(config)
    data = prepare_learning_data(plant, config, progress=False)
    fitted = fit_surrogate(data.learning_set, config)
    new_data, new_fit = iterate_learning(plant, config, data, fitted, progress=False)
    n_open_loop = data.learning_set.labels.size
    added = [r["windows_added"] for r in new_data.rounds]
    # 3 states x 50 samples (warm-up included), each giving 50 - 2 * 20 windows, per round.
    assert added == [3 * 10]
    assert new_data.learning_set.labels.size == n_open_loop + sum(added)
    np.testing.assert_array_equal(new_data.learning_set.features[:n_open_loop],
                                  data.learning_set.features)
    assert new_fit.params is not fitted.params
    # The added windows are exactly those of the recorded first-round closed loop.
    collect = dataclasses.replace(config, closed_loop=config.iterate.collection(0))
    controller = make_controller(config.controller_settings(), fitted.predict, plant.u_lo,
                                 plant.u_hi, plant.n_y)
    result, _, _ = run_closed_loop(plant, controller, fitted.params, collect)
    first = build_learning_set(result.y[0], result.u[0], 20, economic_cost(0.0))
    np.testing.assert_allclose(closed_loop_windows(result, config).features[:10], first.features)
    np.testing.assert_allclose(new_data.learning_set.labels[n_open_loop:n_open_loop + 10],
                               first.labels)
    # metrics.json's "data" entry says what each round did.
    info = new_data.info()
    assert [r["round"] for r in info["iterate_rounds"]] == [1]
    assert info["n_windows"] == n_open_loop + sum(added)
