"""The test process's start: the process environment (headless MuJoCo rendering above all) must
be chosen before any test module imports mujoco or torch (through bench or directly), whatever
order pytest collects them in; the CLI does the same in bench.cli.main."""
from bench.io import process_defaults

process_defaults()
