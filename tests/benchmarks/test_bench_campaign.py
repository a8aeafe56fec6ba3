"""benchmarks.bench_campaign: the campaign's configuration timed in children, beside an older commit's code."""

from __future__ import annotations

import json
import platform

import pytest

from benchmarks import bench_campaign

x86 = pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="portable numerics pin x86-64 CPUs")


def _check_rows(result: dict) -> None:
    assert (result["network"], result["torch_threads"]) == ("smooth_ego", 1)
    for row in result["median"].values():
        assert row["decisions_per_s"] > 0
        assert row["core_hours_full_budget"] == pytest.approx(164_000 / row["decisions_per_s"] / 3600)
        assert row["ms_per_decision"]["update"] > 0  # the trainer's sections, updates among them


@x86
def test_the_campaign_configuration_is_timed_in_a_portable_child(tmp_path):
    out = tmp_path / "campaign.json"
    assert bench_campaign.main(["--decisions", "4", "--rounds", "1", "--output", str(out)]) == 0
    result = json.loads(out.read_text())
    _check_rows(result)
    assert result["numerics"] == ["portable", "native"]  # the campaign's, and a run that stays on one machine
    assert set(result["samples"]) == {"current portable", "current native"}
    assert "current_over_baseline" not in result
    assert "goal: at most 2 core-hours" in bench_campaign.format_table(result)


@x86
@pytest.mark.slow
def test_an_older_commit_is_timed_beside_in_every_round(tmp_path):
    out = tmp_path / "campaign.json"
    argv = ["--decisions", "4", "--rounds", "1", "--numerics", "portable", "--baseline-commit", "HEAD",
            "--side-by-side", "--output", str(out)]  # fmt: skip
    assert bench_campaign.main(argv) == 0
    result = json.loads(out.read_text())
    _check_rows(result)
    assert result["side_by_side"] and set(result["samples"]) == {"current portable", "baseline portable"}
    (ratio,) = result["current_over_baseline"]["portable"]["per_round"]
    current, baseline = result["samples"]["current portable"][0], result["samples"]["baseline portable"][0]
    assert ratio == pytest.approx(current["decisions_per_s"] / baseline["decisions_per_s"])
    assert "| baseline (HEAD) | portable |" in bench_campaign.format_table(result)


def test_counts_below_one_are_refused(capsys):
    with pytest.raises(SystemExit):
        bench_campaign.main(["--decisions", "0"])
    assert "--decisions must be at least 1, got 0" in capsys.readouterr().err


def test_side_by_side_needs_a_baseline(capsys):
    with pytest.raises(SystemExit):
        bench_campaign.main(["--side-by-side"])
    assert "--side-by-side needs --baseline-commit" in capsys.readouterr().err
