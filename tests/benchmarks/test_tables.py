"""The paper-table builder on fixture results: the cutoff rule, mean +- std, the fixed-tick column, the tests of ours
against base and the curves, checked by hand."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings

import pytest

from benchmarks import tables


def _run(experiment: str, seed: int, ticks: list[int], objects: list[int], network: str = "fast",
         **config) -> dict:  # fmt: skip
    episode = {"seed": 0, "ticks": ticks, "objects": objects, "robot_collisions": [0] * len(ticks)}
    return {
        "experiment": experiment,
        "seed": seed,
        "config": {"network": network, "seed": seed, **config},
        "evaluation": {"episodes": [episode]},
    }


def _write(root, runs: list[dict]):
    for run in runs:
        folder = root / run["experiment"] / run["config"]["network"]
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"seed_{run['seed']}.json").write_text(json.dumps(run))
    return root


@pytest.fixture
def results(tmp_path):
    return _write(tmp_path, [
        _run("rescue_4-small_empty-ours", 0, [0, 1000, 2000], [0, 5, 10]),
        _run("rescue_4-small_empty-ours", 1, [0, 1000, 3000], [0, 4, 10]),
        _run("rescue_4-small_empty-base", 0, [0, 5000], [0, 8]),
        _run("rescue_4-small_empty-base", 1, [0, 3000], [0, 6]),
    ])  # fmt: skip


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
    assert "| fast | 3000 | 10.00 +- 0.00 (2) \\| 9.56 +- 0.28" in text and "| rescue_4 | large_empty | - | - |" in text


def test_command_writes_tables_and_curves(results, capsys):
    assert tables.main(["--results", str(results), "--tables", "II"]) == 0
    assert "Table II" in (results / "tables.md").read_text()
    assert (results / "curves_rescue_4_small_empty_fast.png").stat().st_size > 1000


def test_the_fixed_tick_column_defaults_per_table_and_the_option_overrides_it(results, capsys):
    assert tables.FIXED_TICKS == {"I": 20000, "II": 1000, "III": 20000}
    text = tables.to_markdown(tables.build_table("II", tables.load_results(results)))
    header = text.splitlines()[2]
    assert header.endswith("| ours: at 1000 ticks | base: at 1000 ticks |")
    # At tick 1000: ours 5 and 4; base floor(8 * 1000 / 5000) = 1 and floor(6 * 1000 / 3000) = 2.
    row = next(line for line in text.splitlines() if line.startswith("| rescue_4 | small_empty |"))
    assert row.endswith("| 4.50 +- 0.50 (2) | 1.50 +- 0.50 (2) |")
    assert row.startswith("| rescue_4 | small_empty | fast | 3000 | 10.00 +- 0.00 (2) \\| 9.56 +- 0.28 |")
    assert "| rescue_4 | large_empty | - | - | - \\| 19.52 +- 0.21 | - \\| 18.49 +- 0.72 | - | - | - | - | - |" in text
    assert tables.main(["--results", str(results), "--tables", "II", "I", "--fixed-cutoff", "2000"]) == 0
    written = (results / "tables.md").read_text()
    assert "| ours: at 2000 ticks | base: at 2000 ticks |" in written and "at 20000 ticks" not in written
    assert "| 8.50 +- 1.50 (2) | 3.50 +- 0.50 (2) |" in written
    with pytest.raises(SystemExit) as refused:  # off the 100-tick grid: a cell would silently be read at 2000
        tables.main(["--results", str(results), "--fixed-cutoff", "2050"])
    assert refused.value.code == 2 and "multiple of 100" in capsys.readouterr().err
    assert tables.row_fixed_ticks()[("lifting_4", "small_empty")] == (20000,)  # a row of Tables I and III
    assert tables.row_fixed_ticks(3000)[("rescue_4", "large_empty")] == (3000,)


def test_ours_against_base_on_the_per_run_values_at_the_cutoff(results):
    row = tables.build_table("II", tables.load_results(results))["rows"][0]
    # At the 3000-tick cutoff: ours 10 and 10, base 4 and 6. Welch: t = 5 / sqrt(0 / 2 + 2 / 2) = 5 with
    # (2 / 2) ** 2 / ((2 / 2) ** 2 / 1) = 1 degree of freedom (a Cauchy law), so p = 1 - 2 atan(5) / pi. Rank test,
    # tie and all: U = 4, the largest of the C(4, 2) = 6 splits of the four runs into two pairs, so p = 2 / 6 (the
    # normal approximation would say 0.221, less than any split of 2 against 2 can give).
    test = row["significance"]
    assert (test.n_ours, test.n_base) == (2, 2)
    assert test.welch_p == pytest.approx(1 - 2 * math.atan(5) / math.pi)
    assert test.rank_p == pytest.approx(2 / 6)
    line = next(line for line in tables.to_markdown(tables.build_table("II", tables.load_results(results)))
                .splitlines() if line.startswith("| rescue_4 | small_empty |"))  # fmt: skip
    assert "| 2, 2 | 0.126 | 0.333 |" in line
    assert tables.build_table("II", {})["rows"][0]["significance"] is None


def test_rows_without_a_test_say_why_and_never_print_nan(tmp_path):
    loaded = tables.load_results(_write(tmp_path, [
        _run("rescue_4-small_empty-ours", 0, [0, 1000], [0, 10]),
        _run("rescue_4-small_empty-base", 0, [0, 1000], [0, 9]),
        _run("rescue_4-small_empty-base", 1, [0, 1000], [0, 8]),
        _run("rescue_4-large_empty-ours", 0, [0, 1000], [0, 20]),
    ]))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        text = tables.to_markdown(tables.build_table("II", loaded))
    small, large = (line for line in text.splitlines() if line.startswith("| rescue_4 |"))
    assert "| 1, 2 | n/a | n/a |" in small  # one run of ours: no test
    assert "| - | - | - |" in large  # no base results: nothing to test against
    assert "nan" not in text and "'n/a': the test is not defined" in text


def test_runs_of_different_networks_get_rows_of_their_own_and_are_never_pooled(tmp_path):
    loaded = tables.load_results(_write(tmp_path, [
        _run("rescue_4-small_empty-ours", 0, [0, 1000], [0, 10]),
        _run("rescue_4-small_empty-ours", 1, [0, 1000], [0, 8]),
        _run("rescue_4-small_empty-base", 0, [0, 4000], [0, 8]),
        _run("rescue_4-small_empty-ours", 2, [0, 500], [0, 10], network="paper"),
    ]))  # fmt: skip
    rows = [r for r in tables.build_table("II", loaded)["rows"] if r["layout"] == "small_empty"]
    assert [r["network"] for r in rows] == ["fast", "paper"]
    fast, paper = rows
    # fast: ours' mean (9) first exceeds 9 - 0.5 at tick 1000 (base only at 4000); paper: ours alone, done at 500.
    assert (fast["cutoff_ticks"], paper["cutoff_ticks"]) == (1000, 500)
    assert (fast["cells"]["ours"]["ours"].runs, fast["cells"]["ours"]["ours"].mean) == (2, 9.0)
    assert (paper["cells"]["ours"]["ours"].runs, paper["cells"]["ours"]["ours"].mean) == (1, 10.0)
    assert paper["cells"]["base"]["ours"] is None and paper["significance"] is None
    assert fast["significance"].n_ours == 2
    text = tables.to_markdown(tables.build_table("II", loaded))
    assert "| rescue_4 | small_empty | paper | 500 | 10.00 +- 0.00 (1) \\|" in text
    paths = tables.plot_curves(loaded, tmp_path)
    assert [p.name for p in paths] == ["curves_rescue_4_small_empty_fast.png", "curves_rescue_4_small_empty_paper.png"]
    unnamed = {"experiment": "rescue_4-small_empty-ours", "seed": 7, "evaluation": {"episodes": []}}
    with pytest.raises(ValueError, match="rescue_4-small_empty-ours seed 7 records no config.network"):
        tables.by_network({"rescue_4-small_empty-ours": [unnamed]})


def test_results_in_the_wrong_folder_or_the_old_layout_are_refused_by_name(tmp_path, capsys):
    root = _write(tmp_path / "misfiled", [_run("rescue_4-small_empty-ours", 0, [0, 1000], [0, 10])])
    (root / "rescue_4-small_empty-ours" / "fast").rename(root / "rescue_4-small_empty-ours" / "paper")
    with pytest.raises(ValueError, match="with the fast network, not of rescue_4-small_empty-ours with paper"):
        tables.load_results(root)
    old = tmp_path / "old" / "rescue_4-small_empty-ours"
    old.mkdir(parents=True)
    (old / "seed_0.json").write_text(json.dumps(_run("rescue_4-small_empty-ours", 0, [0, 1000], [0, 10])))
    with pytest.raises(ValueError, match="old layout: move each"):
        tables.load_results(tmp_path / "old")
    assert tables.main(["--results", str(tmp_path / "old")]) == 2
    assert "old layout" in capsys.readouterr().err
    # The suite refuses them too, before training: read as missing, they would be trained again.
    from benchmarks import paper

    runs = tmp_path / "runs"
    command = [
        "--experiments",
        "rescue_4-small_empty-ours",
        "--results",
        str(tmp_path / "old"),
        "--runs-root",
        str(runs),
    ]
    assert paper.main(command) == 2
    assert "old layout: move each" in capsys.readouterr().err and not runs.exists()


def test_significance_of_clearly_different_samples():
    test = tables.significance([1.0, 2.0, 3.0, 4.0, 5.0], [11.0, 12.0, 13.0, 14.0, 15.0])
    assert (test.n_ours, test.n_base) == (5, 5)
    assert test.welch_p < 0.05 and test.rank_p < 0.05
    assert test.rank_p == pytest.approx(2 / math.comb(10, 5))  # exact: the most extreme of C(10, 5) rankings, x2
    assert tables.significance([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == tables.Significance(3, 3, 1.0, 1.0)
    # Ties within a side (two runs at 9.65, as Table I's lifting row had) keep the test exact: every ours run above
    # every base run is 2 of the 20 splits, not the 0.077 of scipy's normal approximation for tied samples.
    tied = tables.significance([9.65, 9.30, 9.65], [7.90, 8.85, 7.85])
    assert tied.rank_p == pytest.approx(2 / 20)
    # A tie across the sides: U = 8.5 of 9; the splits with U >= 8.5 are 2 of 20 (the 9.30s swap), x2.
    assert tables.significance([9.65, 9.30, 9.70], [7.90, 9.30, 7.85]).rank_p == pytest.approx(4 / 20)
    with pytest.raises(dataclasses.FrozenInstanceError):
        test.welch_p = 0.5


def test_significance_is_not_applicable_where_the_tests_are_not_defined():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # scipy warns (RuntimeWarning) on constant samples: none may get out
        assert tables.significance([10.0] * 3, [10.0] * 3) == tables.Significance(3, 3, None, None)
        assert tables.significance([9.65] * 4, [9.65] * 2) == tables.Significance(4, 2, None, None)
        assert tables.significance([10.0], [1.0, 2.0, 3.0]) == tables.Significance(1, 3, None, None)
        assert tables.significance([], []) == tables.Significance(0, 0, None, None)
        # Both constant but different: Welch's standard error is 0 (not defined), the ranks still differ: U = 9,
        # the most extreme of the C(6, 3) = 20 splits, on either side.
        apart = tables.significance([10.0] * 3, [8.0] * 3)
        assert apart.welch_p is None
        assert apart.rank_p == pytest.approx(2 / 20)
        # One constant sample: both tests are defined (scipy warns of precision loss all the same).
        one = tables.significance([10.0, 10.0], [8.0, 9.0])
        assert one.welch_p is not None and one.rank_p is not None
    assert [tables.p_text(p) for p in (None, 0.12345, 0.001, 0.00012)] == ["n/a", "0.123", "0.001", "1.2e-04"]


def test_curves_draw_every_run_thin_and_each_mean_thick(results):
    loaded = tables.load_results(results)
    runs = {"ours": loaded["rescue_4-small_empty-ours"], "base": loaded["rescue_4-small_empty-base"]}
    fig = tables.curve_figure("rescue_4", "small_empty", runs, 3000, (1000,))
    (ax,) = fig.axes
    by_gid = {gid: [line for line in ax.lines if line.get_gid() == gid] for gid in ("run", "mean", "cutoff", "fixed")}
    assert [len(lines) for lines in by_gid.values()] == [4, 2, 1, 1]
    assert all(line.get_linewidth() < mean.get_linewidth() for line in by_gid["run"] for mean in by_gid["mean"])
    assert by_gid["cutoff"][0].get_xdata()[0] == 3000 and by_gid["fixed"][0].get_xdata()[0] == 1000
    ours_mean = next(line for line in by_gid["mean"] if line.get_label().startswith("ours"))
    assert ours_mean.get_ydata()[10] == 4.5 and ours_mean.get_xdata()[10] == 1000  # (5 + 4) / 2 at tick 1000
    assert len(ours_mean.get_xdata()) == 51  # padded to base's 5000 ticks: each run holds its final count
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert labels == ["ours: mean of 2 runs", "base: mean of 2 runs", "cutoff: 3000 ticks", "fixed tick: 1000 ticks",
                      "thin lines: one run (seed) each"]  # fmt: skip
    assert ax.get_xlabel() == "simulated ticks (1/240 s)" and ax.get_ylabel().startswith("objects gathered")
    paths = tables.plot_curves(loaded, results)
    assert paths == [results / "curves_rescue_4_small_empty_fast.png"] and paths[0].stat().st_size > 1000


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
    result = json.loads((tmp_path / "results" / "rescue_1-small_empty-base" / "fast" / "seed_0.json").read_text())
    assert result["train"]["action"] == "trained" and result["config"]["network"] == "fast"
    assert result["device"].startswith(("cpu", "cuda")) and "commit" in result
    assert len(result["evaluation"]["episodes"]) == 1
    assert paper.main(args) == 0  # finished: kept as it is
    assert tables.load_results(tmp_path / "results")["rescue_1-small_empty-base"][0]["seed"] == 0
    # The same experiment and seed with another network is a run of its own: trained, not skipped as done.
    assert paper.main([a if a != "network=fast" else "network=fast_fullres" for a in args]) == 0
    other = json.loads(
        (tmp_path / "results" / "rescue_1-small_empty-base" / "fast_fullres" / "seed_0.json").read_text()
    )
    assert other["train"]["action"] == "trained" and other["config"]["network"] == "fast_fullres"
    assert (tmp_path / "runs" / "rescue_1-small_empty-base" / "fast_fullres" / "seed_0" / "checkpoint.pt").is_file()
    runs = tables.load_results(tmp_path / "results")["rescue_1-small_empty-base"]
    assert sorted(tables.network_of(r) for r in runs) == ["fast", "fast_fullres"]


def test_a_finished_episode_holds_its_final_count_in_the_mean_curve():
    from marl_agents.evaluate import TICK_GRID, mean_curve

    # The 10th object at tick 3876: between grid points, and the episode's last tick.
    episode = {"ticks": [0, 1200, 3876], "objects": [0, 9, 10]}
    short = {"ticks": [0, 150], "objects": [0, 1]}
    curve = mean_curve([episode, episode])
    assert curve[-1] == 10.0 and len(curve) == 3900 // TICK_GRID + 1
    assert curve[1200 // TICK_GRID] == 9.0 and curve[3800 // TICK_GRID] == 9.0  # interpolated, then floored
    assert mean_curve([episode, short])[-1] == (10 + 1) / 2


def test_paper_suite_rebuilds_a_run_from_its_kept_state_and_removes_it_when_the_result_lands(tmp_path):
    from benchmarks import paper
    from marl_agents.config import train_config
    from marl_agents.trainer import Trainer

    experiment, keep = "rescue_1-small_empty-base", tmp_path / "kept"
    settings = dict(total_decisions=8, warmup_decisions=2, batch_size=2, buffer_size=8, checkpoint_every=4,
                    env={"max_cycles": 5})  # fmt: skip
    network = "fast"
    # A run that kept its state at decision 4 on a machine that is gone with its run folder.
    trainer = Trainer(train_config(experiment, network=network, **settings), tmp_path / "gone", progress=False,
                      tracker=False, keep_to=keep / experiment / network / "seed_0")  # fmt: skip
    while trainer.step < 4:
        trainer._one_step()
    trainer.save_checkpoint()
    trainer.close()
    args = ["--experiments", experiment, "--seeds", "1", "--episodes", "1", "--runs-root", str(tmp_path / "runs"),
            "--results", str(tmp_path / "results"), "--keep-root", str(keep), "total_decisions=8",
            "warmup_decisions=2", "batch_size=2", "buffer_size=8", "checkpoint_every=4",
            "env.max_cycles=5", "network=fast"]  # fmt: skip
    assert paper.main(args) == 0
    result = json.loads((tmp_path / "results" / experiment / network / "seed_0.json").read_text())
    assert result["train"]["action"] == "rebuilt" and result["config"]["network"] == network
    assert not keep.exists() or not any(keep.iterdir()), "the kept folder outlived its result"


def test_runs_of_different_methods_are_never_pooled_in_one_cell(tmp_path):
    ours = "rescue_4-small_empty-ours"
    # How a run executed (threads, workers) and the seed may differ: one method.
    same = _write(tmp_path / "same", [_run(ours, 0, [0, 1000], [0, 10], torch_threads=1),
                                      _run(ours, 1, [0, 1000], [0, 9], torch_threads=2, num_workers=2)])  # fmt: skip
    assert len(tables.load_results(same)[ours]) == 2
    # A noisy radio, or another recipe, among them: refused by name, not averaged into the cell.
    lossy = {"communication": {"drop": 0.5}}
    noisy = _write(tmp_path / "noisy", [_run(ours, 0, [0, 1000], [0, 10]), _run(ours, 1, [0, 1000], [0, 4], env=lossy)])
    with pytest.raises(ValueError, match=r"seed_1.json \(seed 1\) and seed 0 .* differ in env\)"):
        tables.load_results(noisy)
    recipe = _write(tmp_path / "recipe", [_run(ours, 0, [0, 1000], [0, 10]),
                                          _run(ours, 1, [0, 1000], [0, 9], buffer_size=50_000, lr=0.001)])  # fmt: skip
    with pytest.raises(ValueError, match=r"differ in buffer_size, lr\)"):
        tables.load_results(recipe)
    # Another network is another row, as before.
    other = _run(ours, 1, [0, 1000], [0, 9], network="smooth_ego", lr=0.001)
    networks = _write(tmp_path / "networks", [_run(ours, 0, [0, 1000], [0, 10]), other])
    assert len(tables.load_results(networks)[ours]) == 2
