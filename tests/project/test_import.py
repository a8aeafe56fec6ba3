"""sim_env must stay importable without torch, the learner, the integrations' tools (Ray, SuperSuit) or the
test-only scikit-image; marl_agents without Ray."""

import subprocess
import sys

import pytest


def test_importing_sim_env_imports_no_torch():
    code = (
        "import sys, sim_env\n"
        "env = sim_env.parallel_env(team='lifting_2_pushing_2', layout='large_doors', intention='line')\n"
        "env.reset(seed=0)\n"
        "env.step({a: 0 for a in env.agents})\n"
        "unwanted = ('torch', 'torchrl', 'tensordict', 'marl_agents', 'skimage', 'networkx', 'ray', 'supersuit',\n"
        "            'starlette', 'uvicorn')\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in unwanted)\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_version_and_registration():
    import pettingzoo

    import sim_env

    assert sim_env.__version__
    if not hasattr(pettingzoo, "register"):
        pytest.skip(f"PettingZoo {pettingzoo.__version__} has no registry (it came in 1.27)")
    assert "sim_env/Foraging-v2" in pettingzoo.parallel_registry
    assert "sim_env/Rescue-v2" in pettingzoo.parallel_registry


def test_importing_marl_agents_imports_no_ray():
    # Only the package: TorchRL itself imports Ray's replay-buffer support whenever Ray is installed.
    code = ("import sys, marl_agents\n"
            "sys.exit(1 if any(m.split('.')[0] == 'ray' for m in sys.modules) else 0)\n")  # fmt: skip
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
