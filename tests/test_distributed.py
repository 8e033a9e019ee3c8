"""Two processes under ``jax.distributed`` (localhost coordinator, one CPU device each, gloo
collectives) run the scenario-sharded closed loop over a global mesh; every decision equals
the single-process run."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # end to end (a second process): in the slow suite, to keep the default one under 10 min
def test_two_process_sharded_closed_loop_equals_the_single_process_run(tmp_path):
    port, out = str(free_port()), tmp_path / "distributed.npz"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), str(HERE.parent),
                                                        os.environ.get("PYTHONPATH", "")]),
           "XLA_FLAGS": ""}  # one CPU device per process
    workers = [subprocess.Popen([sys.executable, str(HERE / "distributed_worker.py"), str(i),
                                 port, str(out)], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True) for i in range(2)]
    logs = [w.communicate(timeout=300)[0] for w in workers]
    assert [w.returncode for w in workers] == [0, 0], "\n".join(logs)
    sys.path.insert(0, str(HERE))
    from distributed_worker import problem

    loop, params, x0s, warmup, keys = problem()
    single = loop(params, x0s, warmup, keys)
    sharded = np.load(out)
    np.testing.assert_array_equal(sharded["u"], np.asarray(single.u))  # every decision
    np.testing.assert_array_equal(sharded["n_evals"], np.asarray(single.n_evals))
    np.testing.assert_allclose(sharded["y"], np.asarray(single.y), rtol=1e-12, atol=1e-15)
