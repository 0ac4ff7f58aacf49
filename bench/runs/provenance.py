"""A run's provenance (metrics.json "versions"): Python and the distributions that can change a
run's numbers or files, the lock file's hash, the checkout's git commit and the CPU's model name
(floating-point results and speeds differ between CPUs; the machine changes between sessions).
"""
from __future__ import annotations

import platform
import subprocess
from pathlib import Path

from bench.config import REPO_ROOT
from bench.hardware import cpu_flags
from bench.io import CPUINFO, cpuinfo_field

# every distribution that can change a run's numbers or its files
VERSIONED = ("torch", "numpy", "mujoco", "dm-control", "dm-env", "hydra-core", "omegaconf",
             "rerun-sdk", "pandas", "scipy", "gymnasium", "matplotlib", "rce-bench")
LOCK_FILE = REPO_ROOT / "requirements.lock"


def lock_hash(path: Path = LOCK_FILE) -> str:
    """sha256 of the lock file the install came from ("" where the checkout has none)."""
    import hashlib

    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return ""


def versions() -> dict[str, str]:
    """Python, each VERSIONED distribution as installed ("not installed" where absent), the
    lock file's hash, the checkout's git commit, the CPU's model name and its matmul units."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    out["requirements_lock_sha256"] = lock_hash()
    out["git"] = git_commit()
    out["cpu"] = cpu_model()
    out["cpu_units"] = cpu_units()
    return out


MATMUL_UNITS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")


def cpu_units(cpuinfo: Path = CPUINFO) -> str:
    """The CPU's vector and matrix units that set its matmul speed and whether bf16 is fast
    (of MATMUL_UNITS, from its flags; "" where none is known): one model name ("AMD EPYC") covers
    CPUs with and without AVX512-BF16, which these machines have been on different days."""
    have = cpu_flags(cpuinfo)
    return ", ".join(unit for unit in MATMUL_UNITS if unit in have)


def cpu_model(cpuinfo: Path = CPUINFO) -> str:
    """The CPU's model name (Linux's /proc/cpuinfo), else what platform says: floating-point
    results and speeds differ between CPUs (the machine is not the same from one session to the
    next), so each run and benchmark names it."""
    return cpuinfo_field("model name", cpuinfo) or platform.processor() or platform.machine()


def git_commit() -> str:
    """The checkout's short commit ("" outside a git checkout)."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=Path(__file__).parent, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
