"""The first line every benchmark prints: which machine, how loaded, which threads and library versions."""

import os
import platform
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "absent"


def machine_line(threads: int | None = None) -> str:
    """``machine: <cpu>, <n> cores, load avg <1 min>; torch threads <n>; <package> <version> ...``.

    Args:
        threads: torch threads the benchmark runs with; None = what torch reports now (imports torch only if
            it is already loaded, so a benchmark that does not use torch does not pay for it).
    """
    if threads is None:
        import sys

        torch = sys.modules.get("torch")
        threads = torch.get_num_threads() if torch is not None else 1
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    packages = ", ".join(
        f"{p} {_version(p)}" for p in ("numpy", "torch", "osqp", "control", "cvxpy", "drake")
    )
    return (
        f"machine: {_cpu_model()}, {os.cpu_count()} cores, load avg {load:.2f}; torch threads {threads}; "
        f"python {platform.python_version()}, {packages}"
    )
