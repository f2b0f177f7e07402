"""benchmarks/compare_peers.py: the order of its runs and the rows it makes of them (the
children are replaced by a recorder; nothing is meshed)."""
import argparse

import pytest
from _benchmark_scripts import load_benchmark


@pytest.fixture
def peers():
    return load_benchmark("compare_peers")


def _args(repeat_below=30.0):
    return argparse.Namespace(timeout=60.0, million_timeout=900.0, seed=1,
                              gudhi_time_limit=20.0, repeat_below=repeat_below)


def test_the_methods_runs_alternate(peers, monkeypatch):
    calls = []
    seconds = {"default": [0.12, 0.30, 0.14], "gudhi": [0.20, 0.16, 0.50]}

    def child(method, cloud, n, seed, timeout, limit):
        calls.append(method)
        s = seconds[method][sum(c == method for c in calls) - 1]
        return {"seconds": s, "cpu": s, "peak_mib": 90.0, "pre_mib": 80.0, "torus": "yes",
                "notes": []}

    monkeypatch.setattr(peers, "run_child", child)
    rows = peers.measure(["default", "gudhi"], "clifford", 2000, _args())
    assert calls == ["default", "gudhi"] * 3
    assert [r["method"] for r in rows] == ["default", "gudhi"]
    assert [r["seconds"] for r in rows] == [0.14, 0.20]  # the medians of each method's own runs
    assert all(r["n_runs"] == 3 and r["torus"] == "yes" for r in rows)


def test_only_short_first_runs_are_repeated_and_failures_stay_rows(peers, monkeypatch):
    calls = []
    first = {"default": {"seconds": 45.0, "cpu": 45.0, "peak_mib": 1.0, "pre_mib": 0.0,
                         "torus": "yes", "notes": []},
             "gudhi": {"failed": "timeout: not finished in 60 s", "timeout": True,
                       "seconds": 60.0},
             "exact": {"seconds": 1.0, "cpu": 1.0, "peak_mib": 1.0, "pre_mib": 0.0,
                       "torus": "no", "notes": []}}

    def child(method, cloud, n, seed, timeout, limit):
        calls.append(method)
        return dict(first[method])

    monkeypatch.setattr(peers, "run_child", child)
    rows = peers.measure(["default", "gudhi", "exact"], "flat6", 5000, _args())
    assert calls == ["default", "gudhi", "exact", "exact", "exact"]
    by = {r["method"]: r for r in rows}
    assert by["default"]["n_runs"] == 1 and by["default"]["seconds"] == 45.0
    assert by["gudhi"]["seconds"] is None and by["gudhi"]["timeout"]
    assert by["exact"]["n_runs"] == 3 and by["exact"]["torus"] == "no"
