"""The lock file against pyproject.toml and against what is installed (SPEC section 6)."""
import hashlib
import json
import re
import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)")


def parse_lock(text: str) -> tuple[dict[str, Version], set[str]]:
    """pip-compile's output: {name: pinned version}, and the names annotated as coming from
    the project itself ("via rce-bench (pyproject.toml)")."""
    pins: dict[str, Version] = {}
    direct: set[str] = set()
    current = None
    for line in text.splitlines():
        match = PIN.match(line)
        if match:
            current = canonicalize_name(match.group(1))
            pins[current] = Version(match.group(2))
        elif line.strip() and not line.startswith((" ", "#", "-")):
            raise AssertionError(f"lock line is not an exact pin: {line!r}")
        elif current and "rce-bench (pyproject.toml)" in line:
            direct.add(current)
    return pins, direct


def project_requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["dev"]]


def disagreements(lock_text: str, requirements: list[Requirement]) -> list[str]:
    pins, direct = parse_lock(lock_text)
    problems = []
    names = {canonicalize_name(r.name) for r in requirements}
    for req in requirements:
        name = canonicalize_name(req.name)
        if name not in pins:
            problems.append(f"{req} is not in the lock")
        elif not req.specifier.contains(pins[name], prereleases=True):
            problems.append(f"{req} does not admit the locked {name}=={pins[name]}")
    for name in sorted(direct - names):
        problems.append(f"the lock has {name} from pyproject.toml, which no longer asks for it")
    return problems


def test_lock_agrees_with_pyproject():
    assert disagreements((ROOT / "requirements.lock").read_text(), project_requirements()) == []


def test_the_check_finds_a_range_the_lock_breaks_and_a_dependency_it_lacks():
    lock = (ROOT / "requirements.lock").read_text()
    reqs = project_requirements()
    moved = [Requirement("rerun-sdk>=0.47,<0.48") if r.name == "rerun-sdk" else r for r in reqs]
    assert any("does not admit the locked rerun-sdk==" in p for p in disagreements(lock, moved))
    assert any("not in the lock" in p for p in disagreements(lock, reqs + [Requirement("flask>=3")]))
    dropped = [r for r in reqs if r.name != "gymnasium"]
    assert any("no longer asks for it" in p and "gymnasium" in p for p in disagreements(lock, dropped))


def test_every_range_has_an_upper_bound():
    for req in project_requirements():
        assert any(s.operator in ("<", "<=", "==", "~=") for s in req.specifier), str(req)


def test_lock_pins_the_cpu_torch_and_no_cuda_packages():
    pins, _ = parse_lock((ROOT / "requirements.lock").read_text())
    assert str(pins["torch"]) == "2.13.0+cpu"
    cuda = [n for n in pins if n.startswith(("nvidia-", "triton", "cuda-"))]
    assert cuda == []


def test_the_environment_is_the_lock():
    """`make install` installed exactly the locked versions (CI: a fresh venv every run)."""
    pins, _ = parse_lock((ROOT / "requirements.lock").read_text())
    wrong = {}
    for name, pinned in pins.items():
        try:
            installed = Version(version(name))
        except PackageNotFoundError:
            installed = None
        if installed != pinned:
            wrong[name] = (str(pinned), str(installed))
    assert wrong == {}, f"installed versions differ from requirements.lock (make install): {wrong}"


def test_runs_record_the_versions_of_everything_that_can_change_their_numbers():
    from bench.runs.provenance import versions

    out = versions()
    for name in ("torch", "numpy", "mujoco", "dm-control", "hydra-core", "rerun-sdk", "pandas",
                 "scipy", "gymnasium", "matplotlib"):
        assert out[name] == version(name), name
    assert out["requirements_lock_sha256"] == hashlib.sha256(
        (ROOT / "requirements.lock").read_bytes()).hexdigest()
    assert isinstance(out["cpu"], str) and out["cpu"] and isinstance(out["cpu_units"], str)
    json.dumps(out)


def test_the_cpu_model_is_read_from_cpuinfo_else_from_platform(tmp_path):
    import platform

    from bench.hardware import cpu_flags
    from bench.runs.provenance import cpu_model, cpu_units

    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B12\n"
                    "\nprocessor\t: 1\nmodel name\t: AMD EPYC 7B12\n")
    assert cpu_model(info) == "AMD EPYC 7B12"
    info.write_text("model name\t: Intel Xeon\nflags\t\t: fpu avx2 amx_bf16\n")   # the same reader
    assert cpu_model(info) == "Intel Xeon" and cpu_flags(info) == {"fpu", "avx2", "amx_bf16"}
    assert cpu_units(info) == "avx2, amx_bf16"       # the matmul units, in MATMUL_UNITS' order
    info.write_text("model name\t: AMD EPYC\nflags\t\t: avx512_bf16 sse avx2 avx512f\n")
    assert cpu_units(info) == "avx2, avx512f, avx512_bf16"   # one model name, two machines
    assert cpu_flags(tmp_path / "missing") == set()
    info.write_text("processor\t: 0\nmodel name\t: \n")     # no name given: what platform says
    assert cpu_model(info) == (platform.processor() or platform.machine())
    assert cpu_model(tmp_path / "missing") == (platform.processor() or platform.machine())
