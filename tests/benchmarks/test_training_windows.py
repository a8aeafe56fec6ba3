"""benchmarks.training_windows: the probes' per-window figures from a run's episode log."""

from __future__ import annotations

import csv

import pytest

from benchmarks import training_windows as tw

FIELDS = ["step", "objects", "decisions", "robot_collisions"]


def _log(folder, rows):
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / tw.EPISODES_NAME, "w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        writer.writeheader()
        writer.writerows(dict(zip(FIELDS, r, strict=True)) for r in rows)
    return folder


def test_episodes_count_in_the_window_they_ended_in(tmp_path):
    # (step at the episode's end, objects, decisions, robot collisions)
    run = _log(tmp_path / "run", [(400, 2, 400, 40), (3999, 1, 3599, 10), (4000, 6, 1, 0), (9000, 3, 5000, 5)])
    ws = tw.windows(tw.episode_rows(run), 4000)
    assert [(w.start, w.end, w.episodes) for w in ws] == [(0, 4000, 2), (4000, 8000, 1), (8000, 12000, 1)]
    assert ws[0].objects_per_1000 == pytest.approx(1000 * 3 / 3999)
    assert ws[0].collisions_per_decision == pytest.approx(50 / 3999)
    assert [w.partial for w in ws] == [False, False, True]  # the run stopped at 9000, inside its last window


def test_cli_writes_table_json_and_plot_and_refuses_a_folder_without_a_log(tmp_path, capsys):
    run = _log(tmp_path / "run", [(499, 1, 500, 5), (999, 3, 500, 0)])
    assert tw.main([str(run), "--window", "500", "--json", str(tmp_path / "w.json"),
                    "--plot", str(tmp_path / "w.png")]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "| 0-500 | 1 | 2.00 | 0.010 |" in out and "| 500-1000 | 1 | 6.00 | 0.000 |" in out
    assert (tmp_path / "w.png").stat().st_size > 0
    assert '"objects_per_1000": 6.0' in (tmp_path / "w.json").read_text()
    assert tw.main([str(tmp_path / "empty")]) == 2
    assert "holds neither episodes.csv" in capsys.readouterr().err


def test_a_committed_kept_state_gives_the_probe_table_its_figures():
    # docs/reproduction.md's trunk24 row is read from this kept state (its run folder is gone)
    kept = "benchmarks/runs/probes/trunk24/lifting_4-small_empty-ours/trunk24/seed_0"
    ws = tw.windows(tw.episode_rows(kept), 4000)
    assert [round(w.objects_per_1000, 2) for w in ws] == [3.88, 4.11, 2.83, 1.98, 1.54, 1.11]
    assert round(ws[-1].collisions_per_decision, 3) == 0.004 and ws[-1].partial


def test_the_plot_names_each_run_by_what_tells_it_from_the_others():
    runs = ["results/runs/paper/lifting_4-small_empty-ours/smooth_ego/seed_0",
            "results/runs/paper/lifting_4-small_empty-base/smooth_ego/seed_0"]  # fmt: skip
    assert tw.short_names(runs) == ["lifting_4-small_empty-ours/smooth_ego/seed_0",
                                    "lifting_4-small_empty-base/smooth_ego/seed_0"]  # fmt: skip
    assert tw.short_names(["a/b/c/d/e"]) == ["c/d/e"]
    assert tw.short_names(["a/x/seed_0", "a/x/seed_1"]) == ["seed_0", "seed_1"]
    assert tw.short_names(["a/x", "a/x"]) == ["x", "x"]  # never empty, even for the same folder twice


def test_side_by_side_puts_each_run_in_a_column_and_leaves_a_missing_window_blank(tmp_path, capsys):
    early = _log(tmp_path / "seed_0", [(499, 1, 500, 5), (999, 3, 500, 0)])
    late = _log(tmp_path / "seed_1", [(999, 2, 1000, 10), (1200, 4, 200, 0)])
    assert tw.main([str(early), str(late), "--window", "500", "--side-by-side"]) == 0
    out = capsys.readouterr().out
    assert "| decisions | seed_0 | seed_1 |" in out
    assert "| 0-500 | 2.00 (0.010) |  |" in out  # seed_1 ended no episode before 500
    assert "| 500-1000 | 6.00 (0.000) | 2.00 (0.010) |" in out
    assert "| 1000-1500 |  | 20.00 (0.000)* |" in out  # seed_1 stopped at 1200
    assert "| 0-500 | 1 |" not in out  # no per-run tables
