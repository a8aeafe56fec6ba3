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

    networks = re.findall(r"^\s*run (\S+) ", SCRIPT.read_text(), re.M)
    assert networks and set(networks) <= set(NETWORKS), networks


def test_campaign_lanes_name_real_experiments_and_never_share_one():
    first, second = _lane_experiments("lane_1"), _lane_experiments("lane_2")
    assert first and second
    assert not (first | second) - set(experiment_names())
    assert not first & second, f"both lanes run {sorted(first & second)}: they would share run folders"
    assert {
        "rescue_4-small_empty-ours",
        "rescue_4-small_empty-base",
        "rescue_4-large_empty-ours",
        "rescue_4-large_empty-base",
        "lifting_4-large_doors-ours",
        "lifting_4-large_doors-base",
    } <= first | second
