"""The README's commands are real: every `rce-bench` line names a command that exists and parses,
and its smoke commands run on a fresh results folder."""
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def readme_commands(prefix: str) -> list[list[str]]:
    """The README's shell lines (in ```bash blocks) that start with `prefix`, comments dropped."""
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)
    lines = [ln.split("#")[0].strip() for block in blocks for ln in block.splitlines()]
    return [shlex.split(ln) for ln in lines if ln.startswith(prefix)]


def test_every_rce_bench_command_of_the_readme_exists():
    from bench.cli import COMMANDS

    commands = readme_commands("rce-bench ")
    assert len(commands) >= 10
    for words in commands:
        assert words[1] in COMMANDS, words


def test_the_readmes_smoke_commands_run(tmp_path):
    smoke = [w for w in readme_commands("rce-bench run ") if "profile=smoke" in w]
    assert smoke, "the README shows a smoke run"
    for words in smoke:
        out = subprocess.run([sys.executable, "-m", "bench.cli", *words[1:], f"results_dir={tmp_path}",
                              "progress=false"], capture_output=True, text=True, timeout=300,
                             env={**os.environ, "MUJOCO_GL": "egl"})
        assert out.returncode == 0, out.stderr
        assert "status=ok" in out.stdout
