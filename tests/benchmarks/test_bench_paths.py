"""The shortest-path benchmark runs, writes its JSON and checks the three routines agree."""

import json

from benchmarks import bench_paths


def test_bench_paths_smoke(tmp_path, capsys):
    output = tmp_path / "paths.json"
    assert bench_paths.main(["--repeats", "1", "--output", str(output)]) == 0
    results = json.loads(output.read_text())["results"]
    assert [r["layout"] for r in results] == ["small_empty", "small_divider", "large_empty", "large_doors",
                                              "large_tunnels", "large_rooms"]  # fmt: skip
    for r in results:
        assert r["equal_to_scipy"] and r["max_difference_to_skimage"] == 0.0
        assert r["free_cells"] > 1000 and r["grid_search_ms"] > 0
    assert "grid search" in capsys.readouterr().out


def test_bench_paths_rejects_no_repeats(tmp_path):
    import pytest

    with pytest.raises(SystemExit):
        bench_paths.main(["--repeats", "0", "--output", str(tmp_path / "x.json")])
