"""The import contract (pyproject.toml, import-linter) holds, and breaks when a cycle is added."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def lint(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT), "--no-cache"], cwd=root, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(root)}, timeout=120)


def copy_of_bench(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "bench", tmp_path / "bench",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


@pytest.fixture(scope="module", autouse=True)
def _needs_lint_imports():
    if not LINT.exists():
        pytest.skip("import-linter is not installed beside this python (make install)")


def test_the_contract_holds_on_this_checkout(tmp_path):
    out = lint(copy_of_bench(tmp_path))
    assert out.returncode == 0, out.stdout[-2000:]
    assert "3 kept, 0 broken" in out.stdout


@pytest.mark.parametrize("module, line, broken", [
    # rundirs -> runner -> rundirs: a cycle inside one package
    ("runs/rundirs", "from bench.runs import runner  # noqa\n", ("no import cycle",)),
    # the planner importing a run: a lower layer importing a higher one
    ("planning/episodes", "from bench.runs import runner  # noqa\n", ("bench is layered",)),
    # a library module importing the command line
    ("report/tables", "import bench.cli  # noqa\n", ("only the command line imports", "bench is layered")),
])
def test_the_contract_fails_when_a_cycle_or_a_cli_import_is_added_back(tmp_path, module, line, broken):
    root = copy_of_bench(tmp_path)
    source = root / "bench" / f"{module}.py"
    source.write_text(source.read_text() + "\n" + line)
    out = lint(root)
    assert out.returncode != 0
    text = " ".join(out.stdout.split())        # contract names wrap in the report
    for contract in broken:
        verdict = re.search(re.escape(contract) + r".*?\b(KEPT|BROKEN)\b", text)
        assert verdict and verdict.group(1) == "BROKEN", out.stdout[-3000:]
