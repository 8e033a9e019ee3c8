"""The benchmark suite runs end to end at tiny sizes and writes its tables (slow: ~3 min)."""

import json

import pytest


@pytest.mark.slow
def test_benchmark_suite_quick_writes_every_section(tmp_path):
    from benchmarks.suite import SECTIONS, main

    results = main(["--quick", "--out", str(tmp_path)])
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert set(SECTIONS) <= set(on_disk) and on_disk["quick"] is True
    table = (tmp_path / "results.md").read_text()
    for heading in ("One cost evaluation", "One MPC decision", "Batched closed loop",
                    "number of initial states", "horizon N"):
        assert heading in table
    assert all(r["speedup"] > 1 for r in results["closed_loop"])
    assert [r["chunk"] for r in results["states"] if r["states"] == 4] == [2, 2]
