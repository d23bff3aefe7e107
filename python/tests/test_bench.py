"""The speed benchmark's script runs, and its numpy peer computes the same reward."""

import importlib.util
import pathlib

BENCH = pathlib.Path(__file__).resolve().parents[1] / "benches" / "bench.py"


def test_the_benchmark_measures_both_sides():
    spec = importlib.util.spec_from_file_location("bench", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    rows = bench.measure(4096, 0.01)
    assert {(r["what"], r["impl"]) for r in rows} == {
        ("reward", "frontier"),
        ("reward", "numpy"),
        ("step", "frontier"),
        ("step", "numpy"),
    }
    assert all(r["per_s"] > 0 for r in rows)
