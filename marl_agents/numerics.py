"""Portable numerics: a run whose numbers come out the same, bit for bit, on any x86-64 CPU model.

NumPy, OpenCV, numba, PyTorch's own kernels, oneDNN and MKL each pick SIMD code by the CPU they find (AVX-512
where the CPU has it), and on a CPU with native bfloat16 the learner's mixed precision computes in it; each choice
rounds differently. So a run is exact on one CPU model and drifts on another: an env replayed on an AVX-512 CPU
gives other observations than on an AVX2-only one, and its episodes can end at other decisions. Pinned to their
AVX2 code and to float32, they compute the same on every x86-64 CPU that has AVX2 (checked between AMD EPYC
znver3 and znver5: a run resumed from its kept state on the other model rebuilt every transition and ended with
the same policy, bit for bit). The pins are environment variables, read when the libraries load, so they must be
set before Python starts: ``marl-train`` does it for a run with ``numerics=portable`` by starting itself again
with them.
"""

from __future__ import annotations

import os
import platform
import shlex
import sys
from collections.abc import Mapping, Sequence
from typing import NoReturn

from marl_agents.errors import ConfigError

NUMERICS = ("native", "portable")

# Each library's switch to its AVX2 code (the CPUs this package runs on all have AVX2).
PORTABLE_ENVIRONMENT: Mapping[str, str] = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # NumPy's AVX-512 dispatch targets
    "OPENCV_CPU_DISABLE": "AVX512F",  # OpenCV's AVX-512 dispatch (every one of its AVX-512 groups needs AVX512F)
    "NUMBA_CPU_NAME": "haswell",  # the env's numba kernels: the same AVX2 machine code on every CPU
    "ATEN_CPU_CAPABILITY": "avx2",  # PyTorch's own CPU kernels
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # oneDNN's convolutions (no AVX-512, no AMX)
    "DNNL_MAX_CPU_ISA": "AVX2",  # the same, by oneDNN's older name
    "MKL_CBWR": "AVX2",  # MKL's conditional numerical reproducibility: its AVX2 code paths on every CPU
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
}


def portable_platform_name() -> str:
    return f"{platform.machine()}-portable-avx2"


def portable_active(environ: Mapping[str, str] | None = None) -> bool:
    """Whether this process started with every pin of ``PORTABLE_ENVIRONMENT`` (the learner then stays in float32)."""
    environ = os.environ if environ is None else environ
    return all(environ.get(key) == value for key, value in PORTABLE_ENVIRONMENT.items())


def check_numerics(numerics: str) -> None:
    """Refuse ``numerics=portable`` where it cannot hold: on a CPU that is not x86-64, or in a process that started
    without the pins (a library caller must set them before Python starts; marl-train does it itself)."""
    if numerics != "portable":
        return
    if platform.machine() not in ("x86_64", "AMD64"):
        raise ConfigError(f"numerics=portable pins x86-64 CPUs to their AVX2 code; this machine is "
                          f"{platform.machine()}")  # fmt: skip
    if not portable_active():
        pins = " ".join(f"{k}={v!r}" for k, v in PORTABLE_ENVIRONMENT.items())
        raise ConfigError(f"numerics=portable needs these variables set before Python starts: {pins} (marl-train sets "
                          "them itself)")  # fmt: skip


def restart_portable(argv: Sequence[str]) -> NoReturn:
    """Start ``python -m marl_agents.train argv`` again in place of this process, with the pins set."""
    _exec_pinned([sys.executable, "-m", "marl_agents.train", *argv])


def _exec_pinned(command: Sequence[str]) -> NoReturn:
    """Replace this process by ``command`` (looked up on PATH) with the pins added to the environment."""
    sys.stdout.flush()
    sys.stderr.flush()
    os.execvpe(command[0], list(command), {**os.environ, **PORTABLE_ENVIRONMENT})


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m marl_agents.numerics [COMMAND ...]``: run COMMAND with the pins set, or print them as shell
    ``export`` lines (``eval "$(python -m marl_agents.numerics)"``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] in (["-h"], ["--help"]):
        print("usage: python -m marl_agents.numerics [COMMAND ...]\n\n" + " ".join((main.__doc__ or "").split()))
        return 0
    if not argv:
        for key, value in PORTABLE_ENVIRONMENT.items():
            print(f"export {key}={shlex.quote(value)}")
        return 0
    _exec_pinned(argv)


if __name__ == "__main__":
    sys.exit(main())
