"""Installed, not only cloned: a wheel built from the checkout, installed into a fresh
virtual environment outside it, runs a built-in setting from an empty folder."""

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TINY = ["excitation.n_samples=1500", "features.horizon=10", "surrogate.forest.n_estimators=4",
        "surrogate.forest.max_leaf_nodes=50", "closed_loop.t_final=0.6",
        "controller.profile.knots=[0, 5]"]
#: The built-in learned-dynamics setting at a tiny size (a chemostat of 2,000 samples).
TINY_NARX = ["excitation.n_samples=2000", "features.horizon=10", "closed_loop.t_final=3.0",
             "controller.learned_dynamics.mlp.max_epochs=2",
             "controller.learned_dynamics.mlp.widths=[8]",
             "controller.learned_dynamics.mlp.n_members=2", "controller.search.n_iterations=2",
             "closed_loop.initial_states=[[2.0, 5.0]]"]


def run(args, cwd, env=None, timeout=600):
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, (args, done.stdout[-2000:], done.stderr[-3000:])
    return done.stdout


@pytest.mark.slow  # builds and installs a wheel: in the slow suite (CI runs it)
def test_a_wheel_installed_outside_the_checkout_runs_a_built_in_setting(tmp_path):
    pytest.importorskip("build")
    wheels = tmp_path / "wheels"
    run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(wheels),
         str(ROOT)], cwd=tmp_path)
    (wheel,) = wheels.glob("jaxmpc-*.whl")
    # The environment's own jaxmpc is the wheel's; its dependencies (jax, flax, ...) come
    # from this interpreter's site-packages, so that no download is needed.
    env_dir = tmp_path / "env"
    venv.EnvBuilder(system_site_packages=True, with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
         str(wheel)], cwd=tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    # PYTHONPATH and the checkout must not leak in: only the installed package is found.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = run([str(python), "-c", "import jaxmpc, jaxmpc.config as c; "
                 "print(jaxmpc.__file__); print(c.BUILTIN_DIR)"], cwd=empty, env=env)
    module, builtin = where.strip().splitlines()
    assert Path(module).is_relative_to(env_dir) and Path(builtin).is_relative_to(env_dir)
    jaxmpc = str(env_dir / "bin" / "jaxmpc")
    listed = run([jaxmpc, "list"], cwd=empty, env=env)
    assert "paper_dof2" in listed and "beyond_steady" in listed
    sets = [arg for change in TINY for arg in ("--set", change)]
    run([jaxmpc, "run", "paper_dof2", *sets, "--no-plots"], cwd=empty, env=env)
    assert (empty / "runs" / "paper_dof2" / "metrics.json").is_file()
    # The method a config chooses: learned-dynamics MPC, from the wheel's built-in setting.
    sets = [arg for change in TINY_NARX for arg in ("--set", change)]
    run([jaxmpc, "run", "chemostat_learned_dynamics", *sets, "--no-plots"], cwd=empty, env=env)
    metrics = (empty / "runs" / "chemostat_learned_dynamics" / "metrics.json").read_text()
    assert '"kind": "learned_dynamics"' in metrics
    assert (empty / "runs" / "chemostat_learned_dynamics" / "controller.npz").is_file()
    run([jaxmpc, "new", "demo"], cwd=empty, env=env)
    assert (empty / "demo" / "plant.py").is_file()
