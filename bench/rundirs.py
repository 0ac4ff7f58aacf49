"""Where a run lives: `results/runs/<env>/<model>/noise=<level>/seed=<s>/`.

A light module (no torch, no MuJoCo), so that a sweep's parent process can name its runs'
folders without loading either.
"""
from __future__ import annotations

from pathlib import Path

from bench.config import noise_label


def run_path(results_dir: str | Path, env: str, model: str, noise: float, seed: int) -> Path:
    """The folder of one (env, model, noise, seed) under results_dir."""
    return (Path(results_dir) / "runs" / env / model / f"noise={noise_label(noise)}"
            / f"seed={int(seed)}")


def run_dir(cfg) -> Path:
    """The folder of the run a config describes."""
    return run_path(cfg.results_dir, cfg.env.name, cfg.model.name, cfg.noise, cfg.seed)
