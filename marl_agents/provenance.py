"""Where a run's numbers come from: the code's commit, the CPU, the numerics platform and the machine.

The env is deterministic per numerics platform (numba compiles for the host CPU, and numpy and OpenCV pick SIMD paths
by its features), so a result, a behaviour hash or a run's kept state records the platform along with the commit.
"""

from __future__ import annotations

import platform
import socket
import subprocess
from functools import cache
from pathlib import Path
from typing import Any

_ROOT = Path(__file__).resolve().parents[1]


def git_commit() -> dict[str, Any]:
    """The commit of the checkout this code runs from (whatever the working directory), and whether tracked files
    differ from it; ``commit`` is None outside a git checkout (an installed wheel). Read once per process, when first
    asked: a commit made in the checkout while a run goes on changes no code the run has loaded."""
    return dict(_git_commit_at_start())


@cache
def _git_commit_at_start() -> dict[str, Any]:

    def git(*args: str) -> str:
        try:
            done = subprocess.run(["git", *args], cwd=_ROOT, capture_output=True, text=True, check=False)
        except OSError:  # no git on this machine
            return ""
        return done.stdout.strip()

    return {
        "commit": git("rev-parse", "HEAD") or None,
        "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
    }


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``'s where there is one), else the machine's architecture."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return f"{platform.machine()} {value.strip()}"
    return platform.processor() or platform.machine()


def numerics_platform() -> str:
    """``<machine>-<cpu>``: the CPU model numba compiles for, which also decides numpy's and OpenCV's SIMD paths;
    ``<machine>-portable-avx2`` in a process pinned to the same numerics on every CPU (``marl_agents.numerics``)."""
    from marl_agents.numerics import portable_active, portable_platform_name

    if portable_active():
        return portable_platform_name()

    return f"{platform.machine()}-{host_cpu_name()}"


def host_cpu_name() -> str:
    """The CPU model as LLVM names it (``znver3``), which a portable platform's name does not say."""
    import llvmlite.binding

    return llvmlite.binding.get_host_cpu_name()


def machine_id() -> str:
    """This machine, as long as it runs: ``<host name>/<machine id>/<boot id>``.

    A claim on a run names the machine advancing it, so two machines must never share a name. Host name and
    systemd's machine id alone do not ensure that: virtual machines cloned from one image share both (seen here: a
    replacement machine came up as ``vm/3d1219c7c4c5`` like the one it replaced, so a run the old machine had not
    released would have looked like its own). The boot id is new at every boot, so a clone, or this machine after a
    reboot (when no process of the old boot can still be advancing a run), is another machine."""
    parts = [socket.gethostname()]
    for path in (Path("/etc/machine-id"), Path("/proc/sys/kernel/random/boot_id")):
        try:
            value = path.read_text().strip()
        except OSError:
            continue
        if value:
            parts.append(value.replace("-", "")[:12])
    return "/".join(parts)
