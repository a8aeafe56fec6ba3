"""The paper-table builder on fixture results: the cutoff rule and mean +- std checked by hand."""

from __future__ import annotations

import json

import pytest

from benchmarks import tables


def _run(experiment: str, seed: int, ticks: list[int], objects: list[int]) -> dict:
    episode = {"seed": 0, "ticks": ticks, "objects": objects, "robot_collisions": [0] * len(ticks)}
    return {"experiment": experiment, "seed": seed, "evaluation": {"episodes": [episode]}}


@pytest.fixture
def results(tmp_path):
    runs = [
        _run("rescue_4-small_empty-ours", 0, [0, 1000, 2000], [0, 5, 10]),
        _run("rescue_4-small_empty-ours", 1, [0, 1000, 3000], [0, 4, 10]),
        _run("rescue_4-small_empty-base", 0, [0, 5000], [0, 8]),
        _run("rescue_4-small_empty-base", 1, [0, 3000], [0, 6]),
    ]
    for run in runs:
        folder = tmp_path / run["experiment"]
        folder.mkdir(exist_ok=True)
        (folder / f"seed_{run['seed']}.json").write_text(json.dumps(run))
    return tmp_path


def test_cutoff_is_when_the_fastest_method_has_finished(results):
    loaded = tables.load_results(results)
    assert sorted(loaded) == ["rescue_4-small_empty-base", "rescue_4-small_empty-ours"]
    # ours: run A is at 10 from tick 2000, run B (floored) reaches 10 only at tick 3000, so the mean first exceeds
    # 10 - 0.5 at tick 3000; base finishes at tick 5000. The cutoff is the minimum: 3000 ticks.
    assert tables.finish_index(tables.experiment_curve(loaded["rescue_4-small_empty-ours"])) == 30
    assert tables.finish_index(tables.experiment_curve(loaded["rescue_4-small_empty-base"])) == 50
    assert tables.cutoffs(loaded) == {("rescue_4", "small_empty"): 30}


def test_cells_are_mean_and_population_std_over_runs(results):
    table = tables.build_table("II", tables.load_results(results), fixed_cutoff=2000)
    small, large = table["rows"]
    assert (small["layout"], small["cutoff_ticks"], large["cutoff_ticks"]) == ("small_empty", 3000, None)
    ours, base = small["cells"]["ours"], small["cells"]["base"]
    assert (ours["ours"].mean, ours["ours"].std, ours["ours"].runs) == (10.0, 0.0, 2)
    assert (base["ours"].mean, base["ours"].std) == (5.0, 1.0)  # floor(8 * 30 / 50) = 4 and 6
    assert (ours["fixed"].mean, ours["fixed"].std) == (8.5, 1.5)  # 10 and floor(4 + 6 * 1000 / 2000) = 7
    assert (base["fixed"].mean, base["fixed"].std) == (3.5, 0.5)
    assert ours["paper"] == (9.56, 0.28) and base["paper"] == (9.08, 0.45)
    assert large["cells"]["ours"]["ours"] is None
    text = tables.to_markdown(table)
    assert "10.00 +- 0.00 (2) \\| 9.56 +- 0.28" in text and "| rescue_4 | large_empty | - |" in text


def test_command_writes_tables_and_curves(results, capsys):
    assert tables.main(["--results", str(results), "--tables", "II"]) == 0
    assert "Table II" in (results / "tables.md").read_text()
    assert (results / "curves_rescue_4_small_empty.png").stat().st_size > 1000


def test_paper_suite_presets_and_one_resumable_run(tmp_path):
    from benchmarks import paper

    assert len(paper.preset_experiments("foraging")) == 28
    assert paper.preset_experiments("rescue") == ["rescue_4-small_empty-ours", "rescue_4-small_empty-base",
                                                  "rescue_4-large_empty-ours", "rescue_4-large_empty-base"]  # fmt: skip
    assert len(paper.preset_experiments("comparisons")) == 60
    args = ["--experiments", "rescue_1-small_empty-base", "--seeds", "1", "--episodes", "1", "--runs-root",
            str(tmp_path / "runs"), "--results", str(tmp_path / "results"), "network=fast", "total_decisions=4",
            "warmup_decisions=2", "batch_size=2", "buffer_size=8", "env.max_cycles=5"]  # fmt: skip
    assert paper.main(args) == 0
    result = json.loads((tmp_path / "results" / "rescue_1-small_empty-base" / "seed_0.json").read_text())
    assert result["train"]["action"] == "trained" and result["config"]["network"] == "fast"
    assert result["device"].startswith(("cpu", "cuda")) and "commit" in result
    assert len(result["evaluation"]["episodes"]) == 1
    assert paper.main(args) == 0  # finished: kept as it is
    assert tables.load_results(tmp_path / "results")["rescue_1-small_empty-base"][0]["seed"] == 0


def test_a_finished_episode_holds_its_final_count_in_the_mean_curve():
    from marl_agents.evaluate import TICK_GRID, mean_curve

    # The 10th object at tick 3876: between grid points, and the episode's last tick.
    episode = {"ticks": [0, 1200, 3876], "objects": [0, 9, 10]}
    short = {"ticks": [0, 150], "objects": [0, 1]}
    curve = mean_curve([episode, episode])
    assert curve[-1] == 10.0 and len(curve) == 3900 // TICK_GRID + 1
    assert curve[1200 // TICK_GRID] == 9.0 and curve[3800 // TICK_GRID] == 9.0  # interpolated, then floored
    assert mean_curve([episode, short])[-1] == (10 + 1) / 2
