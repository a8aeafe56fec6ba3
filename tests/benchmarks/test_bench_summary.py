"""The one-place benchmark summary, built from fixture results of both benchmarks."""

from __future__ import annotations

from benchmarks.summary import summarize, to_markdown


def test_summary_puts_every_figure_beside_its_reference_or_goal():
    goals = {"raycast": {"min_ratio": 3.0, "max_outside_physics": 0.4}}
    env = {"timestamp": "t0", "machine": {"cpu_count": 2}, "goals": goals,
           "results": [{"config": "lifting_4-small_empty", "observations": "raycast", "decisions_per_s": 63.0,
                        "reference_decisions_per_s": 21.0, "ratio_to_reference": 3.0, "outside_physics_share": 0.5,
                        "hwm_mib": 190.0, "time_shares": {"physics": 0.5, "camera": 0.2, "map_update": 0.05,
                                                          "observation": 0.1, "paths": 0.0, "resets": 0.0,
                                                          "rest": 0.15}}]}  # fmt: skip
    learner = {"timestamp": "t1", "goals": {"training_speedup": 3.0, "paper_update_speedup": 2.0}, "results": {
        "updates_per_s": {"fast/cpu/current": 9.0, "paper/cpu/current": 0.2, "paper/cpu/baseline": 0.1},
        "update_speedup": {"paper": 2.0, "fast": 3.0},
        "replay_memory": {"transitions": 10000, "channels": 5, "mib": 60.0, "reference_mib_float32": 1757.8,
                          "fraction_of_reference": 0.034, "goal_fraction": 0.25},
        "training": [{"configuration": "baseline", "decisions_per_s": 9.5, "over_baseline": 1.0},
                     {"configuration": "current", "decisions_per_s": 30.4, "over_baseline": 3.2}]}}  # fmt: skip
    summary = summarize(env, learner)
    rows = {r["what"]: r for r in summary["rows"]}
    assert rows["lifting_4-small_empty (raycast)"]["ratio"] == 3.0
    assert rows["replay memory, 10000 transitions x 5 channels"]["ratio"] == 0.034
    text = to_markdown(summary)
    assert "| lifting_4-small_empty (raycast) | 63.00 | decisions/s | 21.00 | 3.00 | 3.00 | 0.50 | 190 |" in text
    assert rows["training decisions per second, current"]["ratio"] == 3.2
    assert rows["paper network CPU update, current / baseline"]["goal"] == 2.0
    assert "training decisions per second, baseline" in text
    assert "| lifting_4-small_empty (raycast) | 50.0 | 20.0 | 5.0 | 10.0 | 0.0 | 0.0 | 15.0 |" in text
