"""The test process's start: headless MuJoCo rendering must be chosen before any test module
imports mujoco (through bench or directly), whatever order pytest collects them in; the CLI
does the same in bench.cli.main."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")
