"""benchmarks.bench_numerics: native and portable children, each named by its platform, and a table of ratios."""

from __future__ import annotations

import json
import platform

import pytest

from benchmarks import bench_numerics


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="portable numerics pin x86-64 CPUs")
def test_each_mode_runs_in_its_own_child_and_the_ratios_are_written(tmp_path):
    out = tmp_path / "numerics.json"
    argv = ["--decisions", "3", "--updates", "1", "--rounds", "1", "--torch-threads", "1", "--output", str(out)]
    assert bench_numerics.main(argv) == 0
    result = json.loads(out.read_text())
    assert result["torch_threads"] == 1
    assert result["platforms"]["portable"].endswith("-portable-avx2")
    assert result["platforms"]["native"] != result["platforms"]["portable"]
    assert set(result["portable_over_native"]) == {"env_decisions_per_s", "fast_updates_per_s",
                                                   "smooth_ego_updates_per_s", "fast_update_gflop_per_s",
                                                   "smooth_ego_update_gflop_per_s"}  # fmt: skip
    for mode in ("native", "portable"):  # throughput = the update's arithmetic x its rate
        median = result["median"][mode]
        assert median["fast_update_gflop_per_s"] == pytest.approx(
            median["fast_updates_per_s"] * result["update_gflop"]["fast"], rel=1e-9
        )
    assert all(v > 0 for v in result["portable_over_native"].values())
    assert "| env_decisions_per_s |" in bench_numerics.format_table(result)


def test_counts_below_one_are_refused(capsys):
    with pytest.raises(SystemExit):
        bench_numerics.main(["--rounds", "0"])
    assert "--rounds must be at least 1, got 0" in capsys.readouterr().err


def test_an_updates_arithmetic_grows_with_the_batch_and_the_network():
    from benchmarks.bench_learner import update_gflop

    fast = update_gflop("fast")
    assert fast > 1.0 and update_gflop("smooth_ego") > 1.5 * fast  # the whole-map encoder costs arithmetic
    assert update_gflop("fast", batch=2) * 16 == pytest.approx(fast, rel=1e-6)  # per sample: linear in the batch
