import json
from pathlib import Path

import jax
import numpy as np
import pytest

from jaxmpc.results import RunMetrics

from jaxmpc.cli import main
from jaxmpc.config import config_from_dict, load_config
from jaxmpc.experiment import prepare, run_experiment
from jaxmpc.live import LiveController
from jaxmpc.persistence import load_controller

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_runs.json").read_text())

TINY = {
    "name": "tiny",
    # The paper's shuffled split: the stored reference runs predate the time-block split.
    "learning": {"split": "shuffled_windows"},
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


def test_tiny_experiment_writes_metrics_figures_and_controller(tmp_path, capsys):
    metrics = run_experiment(config_from_dict(TINY), tmp_path / "run", progress=True)
    out = tmp_path / "run"
    # It says what it measured against what, last; its folder says what each file is.
    said = capsys.readouterr().out.splitlines()
    window = metrics["windows"][-1]
    key = list(metrics["average"])[-1]
    assert said[-1] == (
        f"mean output y[0] over [{window[0]:g}, {window[1]:g}], averaged over 2 scenario(s): "
        f"{metrics['average'][key]:.4g} ({metrics['fraction_of']['steady_opt'][key]:.3f} of "
        f"steady_opt 0.08464, {metrics['fraction_of']['periodic_opt'][key]:.3f} of "
        f"periodic_opt 0.097)")
    assert any("dropped as gaps between them" in line for line in said)
    readme = (out / "README.txt").read_text()
    assert all(f"\n{name} " in readme for name in ("metrics.json", "closed_loop.npz",
                                                    "controller.npz", "closed_loop.png"))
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
    untimed = [{k: v for k, v in m.items() if k != "timing"} for m in (metrics, again, on_disk)]
    assert untimed[0] == untimed[1] == untimed[2]
    assert RunMetrics.from_json(on_disk).to_json() == metrics.to_json()  # the record, typed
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


# The MLP case in the slow suite, to keep the default one under 10 minutes (CI runs both).
@pytest.mark.users_compilation  # stored numbers to the last bit
@pytest.mark.parametrize("config", [TINY, pytest.param(TINY_MLP, marks=pytest.mark.slow)],
                         ids=["forest", "mlp"])
def test_redesign_keeps_the_numbers_bit_for_bit(config, tmp_path):
    # tests/data/reference_runs.json holds the per-state means of the code before the
    # experiment layer was redesigned (commit 9e2440b), on the same tiny runs.
    metrics = run_experiment(config_from_dict(config), tmp_path, progress=False, plots=False)
    for got, want in zip(means(metrics), REFERENCE[config["name"]]):
        assert got.keys() == want.keys()
        for key in got:
            assert got[key] == pytest.approx(want[key], rel=1e-12, abs=0)


def test_train_and_evaluate_make_the_decisions_of_jaxmpc_run(tmp_path):
    # The public pipeline and the CLI are one route: the same config (the default time-block
    # split, an MLP searched by multi-start Torczon + gradient) gives the same inputs.
    import jaxmpc

    config_file = tmp_path / "tiny.toml"
    config_file.write_text('name = "tiny_mlp"\n[plant]\nname = "cstr"\n'
                           '[plant.options]\nintegrator = "tsit5"\n'
                           '[excitation]\nn_samples = 2500\nmax_duration = 20\n'
                           '[features]\nhorizon = 20\n[surrogate]\nkind = "mlp"\n'
                           '[surrogate.mlp]\nwidths = [8]\nmax_epochs = 3\nn_members = 2\n'
                           '[controller.profile]\nknots = [0, 4]\n[controller.search]\n'
                           'n_starts = 2\nn_iterations = 5\nsolver = "torczon+gradient"\n'
                           'gradient_steps = 3\n[closed_loop]\nt_final = 1.2\n'
                           'initial_states = [[0.05, 0.05, 0.1], [0.5, 0.0, 0.3]]\n')
    assert main(["run", str(config_file), "--out", str(tmp_path / "run"), "--no-plots"]) == 0
    trained = jaxmpc.train(jaxmpc.load_config(config_file))
    assert trained.setup.config.learning.split == "time_blocks"
    evaluation = jaxmpc.evaluate(trained)
    with np.load(tmp_path / "run" / "closed_loop.npz") as run:
        np.testing.assert_array_equal(evaluation.result.u, run["u"])
        np.testing.assert_array_equal(evaluation.result.y, run["y"])
    summary = trained.summary()
    assert summary["n_train_windows"] + summary["n_test_windows"] < summary["n_windows"]
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["surrogate"]["test_mae"] == summary["test"]["mae"]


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


@pytest.mark.slow  # a whole CLI run: in the slow suite, to keep the default one under 10 min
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
    import jaxmpc.records as records

    def broken(*args, **kwargs):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(records, "write_figures", broken)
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


def test_a_sweep_trains_each_run_once_and_records_its_real_phase_timings(tmp_path):
    from jaxmpc.experiment import run_sweep

    config = config_from_dict(dict(TINY, sweep={"parameter": "surrogate.forest.n_estimators",
                                                "values": [1, 2]}))
    results = run_sweep(config, tmp_path / "sweep", progress=False, plots=False)
    for metrics in results:  # each fitted its own forest: the fit is inside learn_s
        timing = metrics["timing"]
        assert timing["fit_s"] > 0 and timing["learn_s"] >= timing["fit_s"]
        assert timing["first_fit_s"] == pytest.approx(timing["learn_s"])
        saved = json.loads((tmp_path / "sweep" / metrics["name"] / "metrics.json").read_text())
        assert saved["timing"] == timing
