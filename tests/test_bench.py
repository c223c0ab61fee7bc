"""Smoke test of the benchmark program (numbers are not asserted: timing is not a test)."""

from __future__ import annotations

import json

from jaxkin.studies import bench


def test_bench_quick_writes_a_table_and_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--sizes", "301", "--peers", "numpy", "--no-ik", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["sizes"] == [301]
    table = capsys.readouterr().out
    assert "numpy" in table.lower() and "fk" in table.lower()
