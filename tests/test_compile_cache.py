"""The persistent compilation cache of a run: in the user's cache folder by default, moved
or switched off by ``JAXMPC_COMPILATION_CACHE``, a folder set for JAX itself left alone, and
the numbers of a cached program those of a fresh compilation."""

import json
import os
import subprocess
import sys

import pytest

PROBE = """
import json, sys
import jax
from jaxmpc.compile_cache import use_compilation_cache
folder = use_compilation_cache()
print(json.dumps({"folder": None if folder is None else str(folder),
                  "jax": jax.config.jax_compilation_cache_dir}))
"""


def probe(tmp_path, **environment) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("JAX_COMPILATION_CACHE_DIR", "JAXMPC_COMPILATION_CACHE")}
    env.update(environment)
    done = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                          text=True, check=True, cwd=tmp_path)
    return json.loads(done.stdout)


def test_the_cache_lives_in_the_users_cache_folder_and_can_be_moved_or_switched_off(tmp_path):
    home = probe(tmp_path, XDG_CACHE_HOME=str(tmp_path / "cache"))
    assert home == {"folder": str(tmp_path / "cache" / "jaxmpc" / "xla"),
                    "jax": str(tmp_path / "cache" / "jaxmpc" / "xla")}
    moved = probe(tmp_path, JAXMPC_COMPILATION_CACHE=str(tmp_path / "mine"))
    assert moved["jax"] == str(tmp_path / "mine") and (tmp_path / "mine").is_dir()
    assert probe(tmp_path, JAXMPC_COMPILATION_CACHE="off") == {"folder": None, "jax": None}
    own = probe(tmp_path, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "jax"),
                JAXMPC_COMPILATION_CACHE=str(tmp_path / "ignored"))
    assert own["jax"] == str(tmp_path / "jax") and not (tmp_path / "ignored").exists()


@pytest.mark.slow  # three fresh processes, each a tiny seed
def test_a_seed_off_cold_and_warm_gives_the_same_numbers(tmp_path):
    from benchmarks.compile_cache import main

    config = tmp_path / "tiny.toml"
    config.write_text("""name = "tiny"
[plant]
name = "cstr"
options = { integrator = "tsit5" }
[excitation]
n_samples = 2500
max_duration = 20
[features]
horizon = 20
[surrogate.forest]
n_estimators = 2
max_leaf_nodes = 50
[study]
n_random_states = 2
spec_states = false
t_final = 1.2
windows = [[0.6, 1.2]]
""")
    bench = main(["--config", str(config), "--seed", "1", "--rounds", "1",
                  "--out", str(tmp_path / "bench.json")])
    assert bench["largest_change_of_a_state"] == 0.0
    assert bench["cache_entries_per_round"][0] > 0
    assert set(bench["whole_process_s"]) == {"off", "cold", "warm"}
