"""benchmarks/campaign.sh: valid bash, names only real experiments and networks, and its two lanes never share a run
folder."""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from sim_env.experiments import experiment_names

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "campaign.sh"
EXPERIMENT = re.compile(r"\b[a-z]+_\d+(?:_[a-z]+_\d+)*-[a-z_]+-[a-z_]+\b")


def _lane_experiments(name: str) -> set[str]:
    text = SCRIPT.read_text()
    body = re.search(rf"^{name}\(\) \{{\n(.*?)^\}}", text, re.M | re.S)
    assert body, f"{name} not found in {SCRIPT}"
    return set(EXPERIMENT.findall(body.group(1)))


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_campaign_script_parses():
    subprocess.run(["bash", "-n", str(SCRIPT)], check=True)


def test_every_campaign_run_names_a_registered_network():
    from marl_agents.networks import NETWORKS

    text = SCRIPT.read_text()
    networks = {re.search(r"^network=(\S+)$", text, re.M).group(1)}
    networks |= {n for n in re.findall(r"^\s*run (\S+) ", text, re.M) if not n.startswith('"')}
    assert networks and networks <= set(NETWORKS), networks


def test_campaign_lanes_name_real_experiments_and_never_share_one():
    first, second = _lane_experiments("lane_1"), _lane_experiments("lane_2")
    assert first and second
    assert not (first | second) - set(experiment_names())
    assert not first & second, f"both lanes run {sorted(first & second)}: they would share run folders"
    assert {
        "lifting_4-small_empty-ours",
        "lifting_4-small_empty-base",
        "pushing_4-small_empty-ours",
        "pushing_4-small_empty-base",
    } <= first | second


def test_every_lane_run_keeps_its_state_in_the_repository():
    run_function = re.search(r"^run\(\) \{[^\n]*\n(.*?)^\}", SCRIPT.read_text(), re.M | re.S).group(1)
    assert '--keep-root "$keep_root"' in run_function and 'keep_root="$repo/benchmarks/runs"' in SCRIPT.read_text()


def test_the_radio_study_runs_keep_roots_of_their_own():
    # Over another radio a run is another method: it must never share the paper runs' folders, results or kept
    # states (the suite would refuse the other's result; the tables would never pool them).
    text = SCRIPT.read_text()
    radio_function = re.search(r"^radio_run\(\) \{[^\n]*\n(.*?)^\}", text, re.M | re.S).group(1)
    for root in ('--runs-root "$runs_root/radio/$name"', '--results "$radio_results/$name"',
                 '--keep-root "$keep_root/radio/$name"'):  # fmt: skip
        assert root in radio_function
    calls = re.findall(r"^\s*radio_run (\S+) (\S+) (\S+) .*$", text, re.M)
    assert calls and {experiment for *_, experiment in calls} <= set(experiment_names())
    for name, _, _ in calls:
        line = next(c for c in re.findall(r"^\s*radio_run .*$", text, re.M) if c.split()[1] == name)
        assert (name == "perfect") == ("$lossy" not in line), line  # the folder's name says the radio


# Folders whose files are meant to be committed: the kept states the campaign (and --keep-root) writes, and the runs
# a committed study came from. A .gitignore pattern such as "runs/" once hid both, and `git add` then skipped them.
COMMITTED = (
    "benchmarks/runs/lifting_4-small_empty-ours/smooth/seed_0/kept_state.pt",
    "benchmarks/runs/probes/smooth_adam/lifting_4-small_empty-ours/smooth/seed_0/kept_state.pt",
    "benchmarks/results/paper/lifting_4-small_empty-ours/smooth/seed_0.json",
    "benchmarks/results/communication/runs/rescue_4-small_empty-ours-perfect/policies/policy_00015375.pt",
    "benchmarks/runs/radio/drop0.5/rescue_4-small_empty-ours/fast/seed_0/kept_state.pt",
    "benchmarks/results/communication/trained/drop0.5/rescue_4-small_empty-ours/fast/seed_0.json",
    "benchmarks/results/communication/runs/trained/drop0.5/rescue_4-small_empty-ours/fast/seed_0/episodes.csv",
    "benchmarks/results/communication/runs/paper/lifting_4-small_empty-ours/smooth_ego/seed_0/policies/x.pt",
)


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_kept_states_and_committed_runs_are_not_ignored_by_git():
    root = SCRIPT.parents[1]
    if subprocess.run(["git", "-C", str(root), "rev-parse"], capture_output=True, check=False).returncode:
        pytest.skip("not a git checkout")
    done = subprocess.run(["git", "-C", str(root), "check-ignore", "--no-index", "-v", *COMMITTED],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 1, f"git ignores files meant to be committed:\n{done.stdout}"


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_campaign_without_a_command_prints_its_usage_and_fails():
    done = subprocess.run(["bash", str(SCRIPT)], capture_output=True, text=True, check=False)
    assert done.returncode == 2 and "usage: bash benchmarks/campaign.sh start" in done.stderr


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_finished_runs_policies_are_kept_in_the_clone_for_the_study(tmp_path):
    # A finished run's result lands in the clone, its run folder stays on the machine: keep_policies copies what
    # the communication study evaluates (config, episode log, the final policy), once, and skips runs it cannot see.
    function = re.search(r"^keep_policies\(\) \{.*?^\}", SCRIPT.read_text(), re.M | re.S).group(0)
    runs, results, dest = tmp_path / "runs", tmp_path / "results", tmp_path / "dest"
    run = runs / "lifting_4-small_empty-ours" / "smooth_ego" / "seed_0"
    (run / "policies").mkdir(parents=True)
    for name in ("config.yaml", "episodes.csv", "checkpoint.pt"):
        (run / name).write_text(name)
    for step in (1000, 164000, 99000):
        (run / "policies" / f"policy_{step:08d}.pt").write_text(str(step))
    for experiment, seed in (("lifting_4-small_empty-ours", 0), ("rescue_4-small_empty-ours", 3)):
        (results / experiment / "smooth_ego").mkdir(parents=True, exist_ok=True)
        (results / experiment / "smooth_ego" / f"seed_{seed}.json").write_text("{}")
    command = f'{function}\nkeep_policies "$1" "$2" "$3"'
    for _ in range(2):  # the second call finds the copy and leaves it
        subprocess.run(["bash", "-c", command, "bash", str(runs), str(results), str(dest)], check=True)
    kept = dest / "lifting_4-small_empty-ours" / "smooth_ego" / "seed_0"
    assert sorted(p.relative_to(kept).as_posix() for p in kept.rglob("*") if p.is_file()) == [
        "config.yaml", "episodes.csv", "policies/policy_00164000.pt"]  # fmt: skip
    assert not (dest / "rescue_4-small_empty-ours").exists()  # its run folder is not on this machine


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_a_second_start_while_a_lane_runs_is_refused(tmp_path):
    state = tmp_path / "sim-runs"
    state.mkdir()
    lane = subprocess.Popen(["sleep", "30"])
    try:
        (state / "lane_2.pid").write_text(f"{lane.pid}\n")
        done = subprocess.run(["bash", str(SCRIPT), "start"], capture_output=True, text=True, check=False,
                              env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"})  # fmt: skip
    finally:
        lane.kill()
    assert done.returncode == 2, done.stderr
    assert f"lane 2 is already running (pid {lane.pid}); pause it first" in done.stderr
    assert not (tmp_path / "sim-runs" / "paper").exists()  # refused before anything was made


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_start_lane_starts_one_lane_beside_a_running_other(tmp_path):
    # --lane 1 while lane 2 runs: only lane 1 is checked, so it goes on, to the kept states (where the fake Python
    # stops it, before anything starts); --lane 2 is refused, as a plain start is.
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "python").write_text("#!/bin/sh\nexit 1\n")
    (bin_dir / "python").chmod(0o755)
    state = tmp_path / "sim-runs"
    state.mkdir()
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "HOME": str(tmp_path), "RUNS_ROOT": str(tmp_path / "runs")}
    lane = subprocess.Popen(["sleep", "30"])
    try:
        (state / "lane_2.pid").write_text(f"{lane.pid}\n")
        one = subprocess.run(["bash", str(SCRIPT), "start", "--lane", "1"], env=env, capture_output=True, text=True)
        two = subprocess.run(["bash", str(SCRIPT), "start", "--take-over", "--lane", "2"], env=env,
                             capture_output=True, text=True)  # fmt: skip
    finally:
        lane.kill()
    assert one.returncode == 2 and "cannot read the kept states' commits" in one.stderr, one.stderr
    assert two.returncode == 2 and f"lane 2 is already running (pid {lane.pid})" in two.stderr, two.stderr
    assert not (state / "lane_1.pid").exists()


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
@pytest.mark.parametrize(("options", "message"), [
    (["--lane", "3"], "--lane takes 1 or 2, not '3'"), (["--lane"], "--lane takes 1 or 2, not ''"),
    (["--lanes", "1"], "unknown option '--lanes' of start (valid: --take-over, --lane 1|2)")])  # fmt: skip
def test_start_rejects_a_bad_option_naming_the_valid_ones(tmp_path, options, message):
    done = subprocess.run(["bash", str(SCRIPT), "start", *options], capture_output=True, text=True,
                          env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"})  # fmt: skip
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert not (tmp_path / "sim-runs").exists()


def _functions(*names: str) -> str:
    text = SCRIPT.read_text()
    return "\n".join(re.search(rf"^{name}\(\) \{{.*?^\}}", text, re.M | re.S).group(0) for name in names)


@pytest.mark.skipif(shutil.which("bash") is None or shutil.which("git") is None, reason="needs bash and git")
def test_a_run_resumes_under_its_kept_states_commit_and_a_fresh_one_starts_under_the_start_commit(tmp_path):
    import sys

    import torch

    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    for n in (1, 2):
        (repo / "code.py").write_text(f"version = {n}\n")
        subprocess.run([*git, "add", "code.py"], check=True)
        subprocess.run([*git, "commit", "-q", "-m", f"v{n}"], check=True)
    first, second = subprocess.run([*git, "log", "--format=%H"], capture_output=True, text=True,
                                   check=True).stdout.split()[::-1]  # fmt: skip
    keep = tmp_path / "keep"

    def kept(path: str, commit: str) -> None:
        (keep / path).mkdir(parents=True)
        torch.save({"code": {"commit": commit}}, keep / path / "kept_state.pt")

    python_dir = Path(sys.executable).parent  # the kept states are read by this environment's torch
    env = {"PATH": f"{python_dir}:/usr/bin:/bin", "HOME": str(tmp_path)}
    prelude = f'set -euo pipefail\nrepo="{repo}"\nkeep_root="{keep}"\nfresh_tree=FRESH\n'
    functions = _functions("kept_commits", "worktree", "tree_for")

    def tree_for(folder: str) -> subprocess.CompletedProcess:
        command = f'{prelude}{functions}\ntree_for "{keep}/{folder}"'
        return subprocess.run(["bash", "-c", command], env=env, capture_output=True, text=True)

    assert tree_for("lifting_4-small_empty-ours").stdout.strip() == "FRESH"  # nothing kept: the start commit
    kept("lifting_4-small_empty-ours/smooth_ego/seed_1", first)
    kept("probes/smooth_adam/lifting_4-small_empty-ours/smooth/seed_0", second)  # the probes are not the campaign's
    done = tree_for("lifting_4-small_empty-ours")
    tree = Path(done.stdout.strip())
    assert tree == tmp_path / f"sim-campaign-{first[:12]}", done.stderr
    assert (tree / "code.py").read_text() == "version = 1\n"  # the kept state's commit, not HEAD
    assert tree_for("pushing_4-small_empty-ours").stdout.strip() == "FRESH"
    kept("lifting_4-small_empty-ours/smooth_ego/seed_2", second)
    done = tree_for("lifting_4-small_empty-ours")
    assert done.returncode == 2 and "name several commits" in done.stderr
    command = f'{prelude}{functions}\nkept_commits "{keep}" | sort | uniq -c'
    counts = subprocess.run(["bash", "-c", command], env=env, capture_output=True, text=True, check=True).stdout
    assert sorted(line.split()[1] for line in counts.splitlines()) == sorted([first, second])  # probes left out
    assert [line.split()[0] for line in counts.splitlines()] == ["1", "1"]


@pytest.mark.skipif(shutil.which("bash") is None or shutil.which("git") is None, reason="needs bash and git")
def test_start_refuses_when_the_kept_states_cannot_be_read(tmp_path):
    # A Python without torch cannot read the kept states' commits: start must stop there, not run HEAD's code.
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "python"
    fake.write_text("#!/bin/sh\nexit 1\n")
    fake.chmod(0o755)
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "HOME": str(tmp_path), "RUNS_ROOT": str(tmp_path / "runs")}
    done = subprocess.run(["bash", str(SCRIPT), "start"], env=env, capture_output=True, text=True)
    assert done.returncode == 2
    assert "cannot read the kept states' commits" in done.stderr
    assert not (tmp_path / "sim-runs" / "lane_1.pid").exists()


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_the_lanes_train_the_lifting_rows_five_seeds_before_the_pushing_rows_later_ones():
    text = SCRIPT.read_text()
    settings = "\n".join(re.findall(r"^(?:network|seeds|lifting_seeds|pushing_seeds|lossy)=.*$", text, re.M))
    stubs = ('run() { local net="$1"; shift; echo "$1 ${@: -1}"; }\n'  # the experiment and its --seeds N
             'radio_run() { echo "radio $1 $3"; }\nkeep_policies() { echo "keep $3"; }\n'
             'keep_radio_policies() { :; }\n')  # fmt: skip

    def queue(lane: str) -> list[str]:
        prelude = f"set -euo pipefail\nruns_root=R results=S study_runs=T\n{settings}\n{stubs}"
        command = f"{prelude}{_functions('paper_run', lane)}\n{lane}"
        done = subprocess.run(["bash", "-c", command], capture_output=True, text=True, check=True)
        lines = done.stdout.splitlines()
        # every paper run's final policy is kept for the communication study as soon as it lands
        paper_runs = [i for i, line in enumerate(lines) if not line.startswith(("radio ", "keep "))]
        assert all(lines[i + 1] == "keep T/paper" for i in paper_runs), lines
        return [line for line in lines if not line.startswith("keep ")]

    lifting, pushing = "lifting_4-small_empty", "pushing_4-small_empty"
    # --seeds N trains seeds 0 to N-1 (finished ones skipped), so the last N of an experiment is its seed count
    assert queue("lane_1") == [f"{lifting}-ours 1", "radio perfect rescue_4-small_empty-ours",
                               "radio drop0.5 rescue_4-small_empty-ours", f"{lifting}-ours 2", f"{lifting}-ours 3",
                               f"radio drop0.5 {lifting}-ours", f"{pushing}-ours 1", f"{lifting}-ours 4",
                               f"{lifting}-ours 5", f"{pushing}-ours 2", f"{pushing}-ours 3"]  # fmt: skip
    assert queue("lane_2") == [f"{lifting}-base 1", "radio perfect rescue_4-small_empty-base", f"{lifting}-base 2",
                               f"{lifting}-base 3", f"{lifting}-base 4", f"{lifting}-base 5", f"{pushing}-base 1",
                               f"{pushing}-base 2", f"{pushing}-base 3"]  # fmt: skip
