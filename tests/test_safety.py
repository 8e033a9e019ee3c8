"""Nothing escapes, nothing is lost, nothing runs that the user did not name: every file and
folder a user hands us (issue "every file and folder a user hands us").

One test per class of the probe, each feeding a bad input and seeing a clear error naming
the field or file before any data; the three data-loss and wrong-code cases assert that the
file or folder in danger is intact and that the right file's code ran; a property test over
names shows that no variant, run or sweep name leaves ``--out`` or collides silently."""

import json
import os
import socket
import stat
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jaxmpc.cli import main
from jaxmpc.config import config_from_dict, load_config
from jaxmpc.outputs import (
    OutputLocked,
    check_inside,
    check_output_folder,
    folder_name,
    folder_names,
    output_lock,
)

TINY = {
    "name": "tiny",
    "plant": {"name": "cstr", "options": {"integrator": "tsit5"}},
    "excitation": {"n_samples": 2500, "max_duration": 20},
    "features": {"horizon": 20},
    "surrogate": {"kind": "forest", "forest": {"n_estimators": 2, "max_leaf_nodes": 50}},
    "controller": {"profile": {"knots": [0, 4]}, "search": {"n_iterations": 3}},
    "closed_loop": {"t_final": 1.0, "n_random_states": 1, "state_lo": [0.1, 0.1, 0.1],
                    "state_hi": [0.2, 0.2, 0.2]},
}


def toml(table: dict, prefix: str = "") -> str:
    """A TOML text of a nested table (enough for the configs of these tests)."""
    lines, subtables = [], []
    for key, value in table.items():
        if isinstance(value, dict):
            subtables.append((key, value))
        else:
            lines.append(f"{json.dumps(key) if ' ' in key else key} = {json.dumps(value)}")
    text = (f"[{prefix}]\n" if prefix and lines else "") + "".join(l + "\n" for l in lines)
    for key, value in subtables:
        name = f"{prefix}.{key}" if prefix else key
        text += toml(value, json.dumps(name) if " " in key else name)
    return text


@pytest.fixture
def no_data(monkeypatch):
    """Fail the test if any excitation is simulated (every check comes before the data)."""
    import jaxmpc.pipeline_steps as steps

    monkeypatch.setattr(steps, "simulate_excitation",
                        lambda *a, **k: pytest.fail("data generated before the check"))


def run_cli(argv, capsys) -> str:
    """``jaxmpc argv`` that must fail with one line; returns that line."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("jaxmpc: error: "), err
    return err


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# --- the three data-loss and wrong-code cases -------------------------------------------------

def test_a_variant_named_dotdot_writes_inside_out_and_leaves_its_neighbours(tmp_path):
    from jaxmpc.study import study

    neighbour = tmp_path / "seed_0"
    neighbour.mkdir()
    (neighbour / "mine.txt").write_text("a neighbour of the study folder")
    table = dict(TINY, study={"data_seeds": [0], "n_random_states": 1, "spec_states": False,
                              "t_final": 1.0, "windows": [[0.5, 1.0]],
                              "variants": {"..": {}}})
    study(config_from_dict(table), tmp_path / "out", progress=False, plots=False)
    assert snapshot(neighbour) == {"mine.txt": b"a neighbour of the study folder"}
    assert (tmp_path / "out" / folder_name("..") / "seed_0" / "metrics.json").is_file()
    summary = json.loads((tmp_path / "out" / "study.json").read_text())
    assert list(summary["variants"]) == [".."]  # the name as given, beside its folder
    assert summary["study"]["folders"] == {"..": "__"}


def test_force_never_replaces_the_folder_of_the_inputs(tmp_path, capsys, no_data):
    mine = tmp_path / "myplant"
    mine.mkdir()
    (mine / "config.toml").write_text(toml(dict(TINY, name="myplant")))
    (mine / "notes.txt").write_text("my notes")
    before = snapshot(mine)
    for out in (mine, tmp_path):  # the inputs' folder, and a folder holding it
        err = run_cli(["run", str(mine / "config.toml"), "--out", str(out), "--force"], capsys)
        assert "is or contains the folder of the input" in err and "--out" in err
        assert snapshot(mine) == before
    # The library route refuses the same, with force.
    from jaxmpc.experiment import run_experiment

    with pytest.raises(ValueError, match="is or contains the folder of the input"):
        run_experiment(load_config(mine / "config.toml"), mine, force=True, progress=False)
    assert snapshot(mine) == before


def test_a_base_files_factory_runs_that_files_plant(tmp_path):
    shared, mine = tmp_path / "shared", tmp_path / "mine"
    shared.mkdir()
    mine.mkdir()
    plant = textwrap.dedent("""
        from pathlib import Path
        from jaxmpc.plants import cstr_spec

        def make():
            Path(__file__).with_name("ran").write_text(__file__)
            return cstr_spec("tsit5")
    """)
    (shared / "plant.py").write_text(plant)
    (mine / "plant.py").write_text("raise SystemExit('the wrong plant.py ran')\n")
    (shared / "base.toml").write_text('[plant]\nfactory = "plant.py:make"\n')
    (mine / "config.toml").write_text('base = "../shared/base.toml"\nname = "mine"\n'
                                      '[features]\nhorizon = 20\n')
    config = load_config(mine / "config.toml")
    assert config.plant.factory == f"{(shared / 'plant.py').resolve()}:make"  # recorded
    assert config.to_dict()["plant"]["factory"] == config.plant.factory
    from jaxmpc.pipeline import prepare

    prepare(config)
    assert (shared / "ran").read_text() == str((shared / "plant.py").resolve())
    assert not (mine / "ran").exists()
    assert set(config.input_files()) == {(mine / "config.toml").resolve(),
                                         (shared / "base.toml").resolve(),
                                         (shared / "plant.py").resolve()}


# --- collisions and concurrency ---------------------------------------------------------------

def test_variants_that_share_a_folder_are_an_error_naming_both(tmp_path, no_data):
    from jaxmpc.study import study

    table = dict(TINY, study={"data_seeds": [0], "variants": {"a b": {}, "a_b": {}}})
    with pytest.raises(ValueError, match=r"'a b' and 'a_b' would both be written to the "
                                         r"folder 'a_b'"):
        study(config_from_dict(table), tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_a_sweep_with_a_repeated_value_fails_before_its_first_run(tmp_path, no_data):
    from jaxmpc.experiment import run_sweep

    table = dict(TINY, sweep={"parameter": "controller.search.n_iterations",
                              "values": [3, 4, 3]})
    with pytest.raises(ValueError, match=r"\[sweep\] values has 3 more than once"):
        run_sweep(config_from_dict(table), tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists() and not list(tmp_path.iterdir())


def test_a_second_writer_of_a_locked_folder_is_refused_naming_the_holder(tmp_path, capsys,
                                                                        no_data):
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from jaxmpc.outputs import output_lock
            with output_lock({str(tmp_path / 'out')!r}):
                print("locked", flush=True)
                time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        from jaxmpc.study import study

        table = dict(TINY, study={"data_seeds": [0], "variants": {"a": {}}})
        with pytest.raises(OutputLocked, match=rf"being written by process {holder.pid}"):
            study(config_from_dict(table), tmp_path / "out", progress=False)
        config = tmp_path / "c.toml"
        config.write_text(toml(TINY))
        err = run_cli(["run", str(config), "--out", str(tmp_path / "out")], capsys)
        assert f"process {holder.pid}" in err
    finally:
        holder.kill()
        holder.wait()
    with output_lock(tmp_path / "out"):  # a dead holder's lock is taken over
        pass
    assert not list(tmp_path.glob(".out.lock"))


# --- resource bombs -------------------------------------------------------------------------

BOMBS = {
    "closed_loop.state_grid": ({"closed_loop": {"state_grid": [1000, 1000, 1000]}},
                               r"1,000,000,001 initial states x 1 seed\(s\) is more than the "
                               r"cap of 100,000"),
    "closed_loop.n_random_states": ({"closed_loop": {"n_random_states": 10**9}},
                                    r"n_random_states = 1,000,000,000 is more than the cap"),
    "closed_loop.t_final": ({"closed_loop": {"t_final": 1e9}},
                            r"closed_loop.t_final = 1000000000.0 is 50,000,000,000 samples"),
    "learning.n_blocks": ({"learning": {"n_blocks": 10**6}},
                          r"n_blocks = 1,000,000 is more than the cap of 1,000"),
    "closed_loop.cpu_devices": ({"closed_loop": {"cpu_devices": 10000}},
                                r"cpu_devices = 10,000 is more than the cap of 256"),
    "features.horizon": ({"features": {"horizon": 10**7}}, r"horizon = 10,000,000 is more"),
}


@pytest.mark.parametrize("case", sorted(BOMBS))
def test_every_size_has_a_cap_named_in_its_error(case, no_data):
    from jaxmpc.pipeline import prepare

    change, message = BOMBS[case]
    table = {**TINY, **{k: {**TINY.get(k, {}), **v} for k, v in change.items()}}
    with pytest.raises(ValueError, match=message):
        prepare(config_from_dict(table))


def test_the_command_line_caps_workers_and_devices(tmp_path, capsys, no_data):
    config = tmp_path / "c.toml"
    config.write_text(toml(dict(TINY, study={"data_seeds": [0]})))
    err = run_cli(["study", str(config), "--workers", "10000", "--out", str(tmp_path / "o")],
                  capsys)
    assert "--workers = 10,000 is more than the cap of" in err
    err = run_cli(["run", str(config), "--cpu-devices", "10000", "--out",
                   str(tmp_path / "o")], capsys)
    assert "--cpu-devices = 10,000 is more than the cap of 256" in err
    assert not (tmp_path / "o").exists()


# --- values that only failed after the data were made ------------------------------------------

LATE_VALUES = {
    "plant.options.rtol = nan": ({"plant": {"name": "cstr",
                                            "options": {"integrator": "tsit5",
                                                        "rtol": float("nan")}}},
                                 r"rtol must be finite and > 0; got nan"),
    "cost.output_lo = [inf]": ({"cost": {"output_lo": [float("inf")]}},
                               r"output_lo may not be \+inf"),
    "cost.output_lo = [nan]": ({"cost": {"output_lo": [float("nan")]}},
                               r"cost.output_lo\[0\] must be finite; got nan"),
    "learning.stride = 10**6": ({"learning": {"stride": 10**6}},
                                r"learning.stride = 1000000 leaves 1 window"),
    "learning.n_blocks = 1000": ({"learning": {"n_blocks": 1000}},
                                 r"2460 windows in 1000 blocks leave 0 training"),
    "guard.drift_threshold = 0": ({"guard": {"drift_threshold": 0.0}},
                                  r"drift_threshold must be > 0; got 0.0"),
    "guard.consistency_threshold = nan": ({"guard": {"consistency_threshold": float("nan")}},
                                          r"guard.consistency_threshold must be finite"),
}


@pytest.mark.parametrize("case", sorted(LATE_VALUES))
def test_values_that_would_fail_after_the_data_are_refused_before(case, no_data):
    from jaxmpc.pipeline import prepare

    change, message = LATE_VALUES[case]
    with pytest.raises(ValueError, match=message):
        prepare(config_from_dict({**TINY, **change}))


def test_an_infinite_threshold_still_means_off():
    config = config_from_dict({**TINY, "guard": {"drift_threshold": float("inf"),
                                                 "consistency_threshold": float("inf")},
                               "cost": {"output_hi": [float("inf")]}})
    assert config.guard.drift_threshold == float("inf")


# --- files we read ----------------------------------------------------------------------------

def _npz_claiming(path: Path, shape: tuple) -> None:
    """An NPZ archive whose one array's header claims ``shape`` of float64 but holds 8
    bytes."""
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    text = repr(header).encode("latin1")
    text += b" " * (-(len(text) + 11) % 64) + b"\n"
    npy = b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text + b"\0" * 8
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("y.npy", npy)
        archive.writestr("u.npy", npy)


def bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """``{case: (file, message)}``: files a loader of NPZ files must refuse, naming it."""
    import pickle

    cases = {}
    raw = tmp_path / "raw.npz"
    raw.write_bytes(pickle.dumps({"y": [1.0]}))
    cases["a raw pickle"] = (raw, "is truncated or not an NPZ archive")
    npy = tmp_path / "plain.npz"
    np.save(tmp_path / "plain.npy", np.zeros(3))
    (tmp_path / "plain.npy").rename(npy)
    cases["a .npy"] = (npy, "is truncated or not an NPZ archive")
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, y=np.array([{"a": 1}], dtype=object), u=np.zeros(1))
    cases["a pickled column"] = (pickled, r"array 'y' holds Python objects")
    huge = tmp_path / "huge.npz"
    _npz_claiming(huge, (10**13,))
    cases["80 TB claimed"] = (huge, r"array '[yu]' claims 80000000000000 bytes")
    return cases


def test_recordings_that_are_not_numeric_npz_archives_are_errors_naming_the_file(tmp_path):
    from jaxmpc.live import load_recording

    for case, (path, message) in bad_files(tmp_path).items():
        with pytest.raises(ValueError, match=message) as caught:
            load_recording(path, ["y"], ["u"])
        assert path.name in str(caught.value), case
    empty = tmp_path / "empty.npz"
    np.savez(empty, y=np.zeros(0), u=np.zeros(0))
    with pytest.raises(ValueError, match=r"empty.npz: needs at least one data row"):
        load_recording(empty, ["y"], ["u"])
    latin = tmp_path / "latin.csv"
    latin.write_bytes("y,u\n1,2\n\xe9\n".encode("latin1"))
    with pytest.raises(ValueError, match=r"latin.csv: a CSV recording must be UTF-8"):
        load_recording(latin, ["y"], ["u"])


@pytest.fixture(scope="module")
def saved_forest(tmp_path_factory):
    from jaxmpc import make_controller, save_controller
    from jaxmpc.surrogates import fit_forest, forest_predict, forest_to_jax
    from helpers import flat_settings

    rng = np.random.default_rng(0)
    x = rng.uniform(0, 0.4, (300, 9))
    params = forest_to_jax(fit_forest(x, x.sum(1), n_estimators=3, max_leaf_nodes=30))
    controller = make_controller(flat_settings(horizon=10, knots=(0, 4), n_iterations=3),
                                 forest_predict, [0.05], [0.45], 1)
    path = tmp_path_factory.mktemp("saved") / "controller.npz"
    save_controller(path, controller, params)
    return path


def _rewrite(source: Path, target: Path, change) -> Path:
    """``source`` (a saved controller) with its header and arrays passed through
    ``change(header, arrays)``."""
    with np.load(source) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(bytes(arrays.pop("__header__")).decode())
    change(header, arrays)
    np.savez(target, __header__=np.frombuffer(json.dumps(header).encode(), np.uint8),
             **arrays)
    return target


def test_controller_files_are_validated_against_their_own_arrays(saved_forest, tmp_path):
    from jaxmpc import load_controller

    for case, (path, message) in bad_files(tmp_path).items():
        with pytest.raises(ValueError, match=message):
            load_controller(path)

    def deep(header, arrays):
        header["static"]["depth"] = 10**9

    with pytest.raises(ValueError, match=r"depth = 1000000000 in the header, but its trees "
                                         r"are \d+ levels deep"):
        load_controller(_rewrite(saved_forest, tmp_path / "deep.npz", deep))

    def out_of_range(header, arrays):
        nodes = arrays["nodes"].copy()
        internal = ~np.isposinf(nodes[0, :, 0].view(np.float32))
        nodes[0, np.flatnonzero(internal)[0], 1] = (10**6 << 8)
        arrays["nodes"] = nodes

    with pytest.raises(ValueError, match=r"index is out of range of the node table"):
        load_controller(_rewrite(saved_forest, tmp_path / "range.npz", out_of_range))
    load_controller(saved_forest)  # the file itself loads


def test_study_json_files_are_checked_before_any_run(tmp_path, capsys, no_data):
    config = tmp_path / "c.toml"
    config.write_text(toml(dict(TINY, study={"data_seeds": [0]})))
    listed = tmp_path / "list.json"
    listed.write_text("[1, 2]")
    err = run_cli(["study", str(config), "--keep-from", str(listed), "--out",
                   str(tmp_path / "o")], capsys)
    assert "--keep-from" in err and "must hold a JSON object; it holds a list" in err
    other = tmp_path / "other.json"
    other.write_text('{"format": 2}')
    err = run_cli(["study", str(config), "--reference-from", str(other), "--out",
                   str(tmp_path / "o")], capsys)
    assert "--yardstick-from" in err and "has no 'perfect_model'" in err
    latin = tmp_path / "latin.toml"
    latin.write_bytes("name = '\xe9'\n".encode("latin1"))
    err = run_cli(["run", str(latin), "--out", str(tmp_path / "o")], capsys)
    assert "latin.toml" in err and "is not UTF-8 text" in err
    assert not (tmp_path / "o").exists()


# --- factories and exits ----------------------------------------------------------------------

def test_any_factory_failure_names_the_factory(tmp_path, capsys, no_data):
    (tmp_path / "boom.py").write_text("def make():\n    raise RuntimeError('the pump is off')\n")
    (tmp_path / "leaves.py").write_text("import sys\nsys.exit(0)\n")
    for factory, message in (("boom.py:make", r"plant factory '.*boom.py:make' raised "
                                              r"RuntimeError\('the pump is off'\)"),
                             ("leaves.py:make", r"plant.factory '.*leaves.py:make': importing "
                                                r".* failed: SystemExit\(0\)")):
        config = tmp_path / f"{factory.partition('.')[0]}.toml"
        config.write_text(toml(dict(TINY, plant={"factory": factory})))
        err = run_cli(["run", str(config), "--out", str(tmp_path / "o")], capsys)
        assert __import__("re").search(message, err), err


def test_a_long_base_chain_is_an_error_not_a_recursion(tmp_path, capsys):
    for i in range(1500):
        (tmp_path / f"c{i}.toml").write_text(f'base = "c{i + 1}.toml"\n' if i < 1499 else "")
    err = run_cli(["run", str(tmp_path / "c0.toml"), "--out", str(tmp_path / "o")], capsys)
    assert "base chain is longer than 32 files" in err and "c0.toml" in err


def test_usage_errors_and_schedulers_are_one_line_naming_the_flag(tmp_path, capsys):
    for argv, message in ((["run"], "the following arguments are required: config "
                                    "(jaxmpc run --help)"),
                          (["run", "paper_dof2", "--bogus"], "unrecognized arguments: --bogus")):
        with pytest.raises(SystemExit) as exit_code:
            main(argv)
        assert exit_code.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
    config = tmp_path / "c.toml"
    config.write_text(toml(dict(TINY, study={"data_seeds": [0]})))
    err = run_cli(["study", str(config), "--scheduler", "", "--out", str(tmp_path / "o")],
                  capsys)
    assert "--scheduler must be a Dask scheduler address" in err


def test_an_unreachable_scheduler_is_reported_naming_it():
    from jaxmpc.study_cluster import CONNECT_TIMEOUT_S, study_client

    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(ValueError, match=rf"scheduler 'tcp://127.0.0.1:{port}' cannot be "
                                         rf"reached within {CONNECT_TIMEOUT_S} s"):
        study_client(scheduler=f"tcp://127.0.0.1:{port}")


# --- permissions ------------------------------------------------------------------------------

def test_written_files_and_folders_follow_the_umask(tmp_path, capsys, monkeypatch):
    from jaxmpc.atomic import atomic_folder, write_text_atomic

    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "a.txt", "a")
        with atomic_folder(tmp_path / "run") as folder:
            (folder / "b.txt").write_text("b")
        monkeypatch.chdir(tmp_path)
        assert main(["new", "my_plant"]) == 0
    finally:
        os.umask(old)
    mode = lambda p: stat.S_IMODE(p.stat().st_mode)  # noqa: E731
    assert mode(tmp_path / "a.txt") == 0o644
    assert mode(tmp_path / "run") == 0o755
    assert mode(tmp_path / "my_plant" / "plant.py") == 0o644
    assert mode(tmp_path / "my_plant" / "config.toml") == 0o644


# --- names never leave --out, never collide silently -------------------------------------------

NAMES = st.text(st.characters(codec="utf-8", exclude_characters="\0"), min_size=0,
                max_size=40)


@settings(max_examples=300, deadline=None)
@given(st.lists(NAMES, min_size=1, max_size=6))
def test_no_name_leaves_out_or_collides_silently(tmp_path_factory, names):
    out = tmp_path_factory.getbasetemp() / "out"
    try:
        folders = folder_names(names, "variants")
    except ValueError as err:  # a collision: named, with both names
        assert "would both be written to the folder" in str(err)
        folders = None
    if folders is not None:  # no collision: one folder per distinct name
        assert len(set(folders.values())) == len(set(names))
    for name in names:
        folder = folder_name(name)
        assert folder not in ("", ".", "..") and "/" not in folder and "\\" not in folder
        assert not folder.startswith(".")
        check_inside(out / folder / "seed_0", out, "a run")


@settings(max_examples=100, deadline=None)
@given(NAMES)
def test_no_sweep_value_or_run_name_leaves_out(tmp_path_factory, value):
    out = tmp_path_factory.getbasetemp() / "out"
    table = dict(TINY, sweep={"parameter": "cost.options.label", "values": [value, "x"]})
    try:
        configs = config_from_dict(table).sweep_configs()
    except ValueError as err:  # the same value twice: refused before any work
        assert value == "x" and "more than once" in str(err)
        return
    try:
        folders = folder_names([c.name for c in configs], "sweep")
    except ValueError as err:  # two values, one folder: named, before any work
        assert "would both be written to the folder" in str(err)
        return
    assert len(set(folders.values())) == 2
    for folder in folders.values():
        check_inside(out / folder, out, "a sweep run")


def test_an_mlp_whose_layers_do_not_chain_is_refused_on_load():
    from jaxmpc.surrogates import get_surrogate
    from jaxmpc.surrogates.mlp import MLPTrainSettings, fit_mlp

    x = np.random.default_rng(0).uniform(size=(400, 9))
    fit = fit_mlp(x, x.sum(1), MLPTrainSettings(widths=(8, 8), max_epochs=2, n_members=2,
                                                batch_size=64), progress=False)
    kind = get_surrogate("mlp")
    arrays, static = kind.to_arrays(fit.params)
    kind.from_arrays(arrays, static)
    arrays["weights/Dense_1/kernel"] = np.zeros((2, 8, 7), np.float32)
    with pytest.raises(ValueError, match=r"layer Dense_1 has kernel \(2, 8, 7\)"):
        kind.from_arrays(arrays, static)
