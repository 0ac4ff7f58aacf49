"""The `rce-bench` command line.

    rce-bench run [KEY=VALUE ...]        one run (model, env, noise, seed, profile, ...)
    rce-bench run --multirun KEY=A,B ... a sweep through Hydra's launcher
    rce-bench list                        the models, envs and profiles there are

Bad input (an unknown name, a wrong type, an invalid value, an unwritable folder) ends with a
one-paragraph message and exit code 2, before anything is written to results/.
"""
from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
GROUPS = ("model", "env", "profile")
USAGE = __doc__.split("\n\n")[1]


class UsageError(Exception):
    """Bad command-line input: reported as one paragraph with exit code 2."""


def group_options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def check_group_overrides(overrides: list[str]) -> None:
    """Name an unknown model/env/profile and list the valid ones (before Hydra's longer text)."""
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.lstrip("+~")
        if sep and key in GROUPS:
            for choice in value.split(","):
                if choice not in group_options(key):
                    raise UsageError(f"unknown {key} {choice!r}; valid: {', '.join(group_options(key))}")


def compose(overrides: list[str]):
    """The run's config: conf/config.yaml + overrides, validated against the typed schema."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from bench.config import register_configs

    check_group_overrides(overrides)
    register_configs()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            return hydra_compose(config_name="config", overrides=overrides)
    except (HydraException, OmegaConfBaseException) as err:
        raise UsageError(_one_paragraph(err)) from None


def _one_paragraph(err: BaseException) -> str:
    """Hydra's message and its causes (where OmegaConf says which key and type) as one line."""
    parts: list[str] = []
    while err is not None:
        lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
        # OmegaConf appends "full_key: ... object_type=..."; keep the key, drop the type dump
        lines = [ln for ln in lines if not ln.startswith(("object_type=", "Set the environment"))]
        text = " ".join(ln.replace("    object_type=Config", "") for ln in lines)
        if text and text not in parts and "$VALUE" not in text:
            parts.append(text)
        err = err.__cause__ or err.__context__
    return ": ".join(parts)


def cmd_run(args: list[str]) -> int:
    from bench.config import ConfigError

    multirun = any(a in ("-m", "--multirun") for a in args)
    overrides = [a for a in args if a not in ("-m", "--multirun")]
    if multirun:
        return _hydra_main(overrides)
    cfg = compose(overrides)
    from bench.registry import UnknownNameError
    from bench.runner import execute, run_dir

    try:
        metrics = execute(cfg)
    except (ConfigError, UnknownNameError, OSError, ValueError) as err:
        raise UsageError(str(err)) from None
    print(summary_line(metrics, run_dir(cfg)))
    return 0 if metrics["status"] == "ok" else 1


def summary_line(m: dict, where) -> str:
    def fmt(key):
        v = m.get(key)
        return "-" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v)

    return (f"{m['model']} {m['env']} noise={m['noise']:g} seed={m['seed']} [{m['profile']}] "
            f"status={m['status']} recon={fmt('recon_loss')} pred={fmt('pred_loss')} "
            f"plan={fmt('plan_loss')} success={fmt('success')} latent_r2={fmt('latent_r2')} "
            f"train={m['train_seconds']:.1f}s plan={m['plan_seconds']:.1f}s -> {where}")


def _hydra_main(overrides: list[str]) -> int:
    """A sweep: Hydra's multirun with the configured launcher (joblib, submitit, ...)."""
    import hydra

    from bench.config import register_configs

    check_group_overrides(overrides)
    register_configs()

    @hydra.main(config_path=str(CONF_DIR), config_name="config", version_base=None)
    def task(cfg) -> float:
        from bench.runner import execute

        os.environ.setdefault("MUJOCO_GL", "egl")
        _setup_logging()
        metrics = execute(cfg)
        return metrics.get("plan_loss")

    sys.argv = [sys.argv[0], "--multirun", *overrides]
    task()
    return 0


def cmd_list(args: list[str]) -> int:
    for group in GROUPS:
        print(f"{group}: {', '.join(group_options(group))}")
    return 0


COMMANDS = {"run": cmd_run, "list": cmd_list}


def _setup_logging() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # "No OpenGL_accelerate module" noise


def main(argv: list[str] | None = None) -> int:
    # Headless MuJoCo rendering on the CPU: set where the process starts, before mujoco loads.
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = sys.argv[1:] if argv is None else list(argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE)
        print(f"commands: {', '.join(COMMANDS)}")
        return 0 if args else 2
    command = COMMANDS.get(args[0])
    _setup_logging()
    try:
        if command is None:
            raise UsageError(f"unknown command {args[0]!r}; valid: {', '.join(COMMANDS)}")
        return command(args[1:])
    except UsageError as err:
        print(f"rce-bench: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rce-bench: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
