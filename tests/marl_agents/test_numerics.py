"""Portable numerics: the pins, what they change in this process, and marl-train starting itself with them."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest
import torch

from marl_agents import numerics, provenance
from marl_agents.checkpoint import load_checked
from marl_agents.config import ConfigError, train_config
from marl_agents.learner import Precision
from marl_agents.trainer import Trainer

TINY = dict(network="fast", total_decisions=12, warmup_decisions=4, batch_size=4, buffer_size=8, checkpoint_every=6,
            target_update_every=5, torch_threads=1, env={"max_cycles": 6})  # fmt: skip
X86 = platform.machine() in ("x86_64", "AMD64")


def _pinned(monkeypatch) -> None:
    for key, value in numerics.PORTABLE_ENVIRONMENT.items():
        monkeypatch.setenv(key, value)


def test_numerics_is_a_choice_named_in_its_refusal():
    with pytest.raises(ConfigError, match="numerics.*native.*portable"):
        train_config("rescue_1-small_empty-base", numerics="fastest")


def test_a_portable_run_without_the_pins_is_refused_before_its_folder_exists(tmp_path, monkeypatch):
    for key in numerics.PORTABLE_ENVIRONMENT:
        monkeypatch.delenv(key, raising=False)
    config = train_config("rescue_1-small_empty-base", numerics="portable", **TINY)
    with pytest.raises(ConfigError, match="NPY_DISABLE_CPU_FEATURES=.*marl-train sets them itself|is aarch64|this ma"):
        Trainer(config, tmp_path / "run", progress=False, tracker=False)
    assert not (tmp_path / "run").exists()


def test_the_pins_name_the_platform_and_keep_the_learner_in_float32(monkeypatch):
    native = provenance.numerics_platform()
    monkeypatch.setattr("marl_agents.learner.cpu_has_native_bfloat16", lambda: True)
    assert Precision.for_device(torch.device("cpu"), amp=True).dtype is torch.bfloat16
    _pinned(monkeypatch)
    assert numerics.portable_active()
    assert provenance.numerics_platform() == f"{platform.machine()}-portable-avx2" != native
    assert Precision.for_device(torch.device("cpu"), amp=True).dtype is None
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "avx512")  # one pin off is not portable
    assert not numerics.portable_active()


@pytest.mark.skipif(not X86, reason="portable numerics pin x86-64 CPUs")
def test_the_command_runner_hands_the_pins_to_a_child_whose_numpy_has_no_avx512():
    code = ("import os; from numpy._core._multiarray_umath import __cpu_features__ as f; "
            "print(os.environ['MKL_CBWR'], any(f.get(x) for x in ('X86_V4', 'AVX512_SKX')))")  # fmt: skip
    out = subprocess.run([sys.executable, "-m", "marl_agents.numerics", sys.executable, "-c", code],
                         capture_output=True, text=True, check=True).stdout.split()  # fmt: skip
    assert out == ["AVX2", "False"]
    exports = subprocess.run([sys.executable, "-m", "marl_agents.numerics"], capture_output=True, text=True,
                             check=True).stdout  # fmt: skip
    assert "export NPY_DISABLE_CPU_FEATURES='X86_V4 AVX512_ICL AVX512_SPR'" in exports
    usage = subprocess.run([sys.executable, "-m", "marl_agents.numerics", "--help"], capture_output=True, text=True,
                           check=True).stdout  # fmt: skip
    assert usage.startswith("usage: python -m marl_agents.numerics [COMMAND ...]")


@pytest.mark.skipif(not X86, reason="portable numerics pin x86-64 CPUs")
def test_marl_train_starts_itself_again_with_the_pins_for_a_portable_run(tmp_path):
    environ = {k: v for k, v in os.environ.items() if k not in numerics.PORTABLE_ENVIRONMENT}
    overrides = [f"{k}={v}" for k, v in TINY.items() if k != "env"] + ["env.max_cycles=6", "numerics=portable",
                                                                       "logger=none"]  # fmt: skip
    subprocess.run([sys.executable, "-m", "marl_agents.train", "rescue_1-small_empty-base", *overrides, "--run-dir",
                    str(tmp_path / "run"), "--no-progress"], env=environ, check=True, capture_output=True)  # fmt: skip
    lineage = load_checked(tmp_path / "run" / "kept_state.pt", kind="kept")["run"]["segments"]
    assert [s["platform"] for s in lineage] == [f"{platform.machine()}-portable-avx2"]
