"""Studies on a real Dask cluster (a scheduler and worker processes on localhost), a worker
killed in the middle; a whole study killed and resumed. The numbers are the serial study's,
bit for bit."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from jaxmpc.config import config_from_dict
from jaxmpc.study import run_study

from test_study import TINY_STUDY

pytest.importorskip("distributed")

#: What a run measures of itself besides its numbers: wall times differ run to run.
TIMING = ("closed_loop_s", "fit_s")


def numbers(summary: dict) -> dict:
    """A study summary without the wall times (``packages`` and the rest stay)."""
    summary = summary.to_json()
    for variant in summary["variants"].values():
        for seed in variant["seeds"]:
            for key in TIMING:
                seed.pop(key)
    return summary


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return numbers(run_study(config_from_dict(TINY_STUDY), out, progress=False, plots=False))


@pytest.mark.slow  # worker processes start JAX and compile: in the slow suite
def test_a_study_on_a_local_cluster_with_a_worker_killed_equals_the_serial_study(tmp_path,
                                                                                 serial,
                                                                                 capsys):
    from distributed import Client, LocalCluster

    config = config_from_dict(TINY_STUDY)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        pids = client.run(os.getpid)
        result = {}
        study = threading.Thread(target=lambda: result.update(
            summary=run_study(config, tmp_path / "out", progress=True, plots=False,
                              client=client)))
        study.start()
        # Kill a worker while it runs a task (its nanny starts a new one; the scheduler
        # gives the task to a live worker).
        deadline = time.time() + 120
        victim = None
        while victim is None and time.time() < deadline:
            busy = [w for w, tasks in client.processing().items() if tasks]
            victim = busy[0] if busy else None
            time.sleep(0.2)
        assert victim is not None, "no task started"
        time.sleep(1.0)
        os.kill(pids[victim], signal.SIGKILL)
        study.join(timeout=600)
        assert not study.is_alive()
        assert victim not in client.scheduler_info()["workers"]
    assert numbers(result["summary"]) == serial
    # Each run is said as it completes, on workers as in one process.
    done = [line for line in capsys.readouterr().out.splitlines() if " done: " in line]
    assert [line.split("(")[1].split(" runs")[0] for line in done] == ["1/4", "2/4", "3/4",
                                                                       "4/4"]


@pytest.mark.slow  # a study process killed and resumed: in the slow suite
def test_a_killed_study_reruns_only_its_incomplete_runs(tmp_path, serial, monkeypatch):
    out = tmp_path / "out"
    config_path = tmp_path / "tiny.toml"
    config_path.write_text(_toml(TINY_STUDY))
    study = subprocess.Popen([sys.executable, "-m", "jaxmpc.cli", "study", str(config_path),
                              "--out", str(out), "--no-plots"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    first = out / "shipped" / "seed_3" / "metrics.json"
    deadline = time.time() + 300
    while not first.is_file() and time.time() < deadline:
        time.sleep(0.2)
    os.kill(study.pid, signal.SIGKILL)
    study.wait(timeout=30)
    assert first.is_file() and not (out / "study.json").exists()
    import jaxmpc.study as study_module

    ran = []
    real = study_module.run_experiment
    monkeypatch.setattr(study_module, "run_experiment",
                        lambda setup, path, **k: ran.append(path.parent.name + "/" + path.name)
                        or real(setup, path, **k))
    config = config_from_dict(TINY_STUDY, tmp_path)
    summary = run_study(config, out, progress=False, plots=False)
    assert "shipped/seed_3" not in ran and len(ran) <= 3
    assert numbers(summary) == serial
    # A run by other code is not reused: the code version is part of the match.
    metrics = json.loads(first.read_text())
    metrics["code"] = "0.0.0+another"
    first.write_text(json.dumps(metrics))
    ran.clear()
    run_study(config, out, progress=False, plots=False)
    assert ran == ["shipped/seed_3"]


def _toml(table: dict, prefix: str = "") -> str:
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
    lines = [f"[{prefix}]"] if prefix else []
    lines += [f"{json.dumps(k) if ' ' in k or '.' in k else k} = {json.dumps(v)}"
              for k, v in scalars.items()]
    for k, v in table.items():
        if isinstance(v, dict):
            name = json.dumps(k) if " " in k else k
            lines.append(_toml(v, f"{prefix}.{name}" if prefix else name))
    return "\n".join(lines) + "\n"


def test_local_study_workers_keep_glibcs_adaptive_malloc():
    """Dask's nannies set MALLOC_TRIM_THRESHOLD_, which halves the speed of XLA's closed loops
    on a CPU; the study's local cluster starts its workers without it."""
    from jaxmpc.study_cluster import study_client

    client = study_client(workers=1)
    try:
        environ = next(iter(client.run(lambda: dict(os.environ)).values()))
    finally:
        client.close()
    assert "MALLOC_TRIM_THRESHOLD_" not in environ
