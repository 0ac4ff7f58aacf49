"""One run = (model, env, noise, seed): data, training, evaluation, planning, outputs.

Everything a run writes goes first into `<run dir>.partial/`, each file atomically, and the
folder is renamed to its fixed path `results/runs/<env>/<model>/noise=<level>/seed=<s>/` only
when the run is complete (status ok or failed), so a kill never leaves a run that looks done.
"""
from __future__ import annotations

import json
import logging
import os
import platform
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from tqdm.auto import tqdm

from bench.config import derived_sizes, noise_label, validate
from bench.data import load_or_generate
from bench.domains import build_domain
from bench.episodes import run_episodes
from bench.evaluate import latent_means, linear_r2, prediction_losses
from bench.io import atomic_write, atomic_write_json, atomic_write_text, check_writable
from bench.models import MODELS, build_model
from bench.recording import record_run
from bench.train import TrainingDiverged, history_csv, train

log = logging.getLogger(__name__)

METRIC_KEYS = ("recon_loss", "pred_loss", "plan_loss", "success", "latent_r2")


def run_dir(cfg) -> Path:
    return (Path(cfg.results_dir) / "runs" / cfg.env.name / cfg.model.name
            / f"noise={noise_label(cfg.noise)}" / f"seed={cfg.seed}")


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def versions() -> dict[str, str]:
    import dm_control
    import hydra
    import mujoco

    out = {"python": platform.python_version(), "torch": torch.__version__,
           "mujoco": mujoco.__version__, "dm_control": getattr(dm_control, "__version__", "?"),
           "hydra": hydra.__version__, "numpy": np.__version__}
    try:
        from importlib.metadata import version

        out["rce_bench"] = version("rce-bench")
    except Exception:  # noqa: BLE001 - not installed as a distribution (running from a checkout)
        out["rce_bench"] = "unknown"
    try:
        out["git"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                    text=True, cwd=Path(__file__).parent, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        out["git"] = ""
    return out


def preflight(cfg) -> Path:
    """Every check that can fail before any work: config values, an unknown model, the folder."""
    validate(cfg)
    MODELS.get(cfg.model.name)
    out = run_dir(cfg)
    check_writable(Path(cfg.results_dir))
    free = shutil.disk_usage(cfg.results_dir).free
    if free < 200 * 2**20:
        raise OSError(f"only {free / 2**20:.0f} MiB free under {cfg.results_dir!r}; "
                      f"a run needs at least 200 MiB (datasets, checkpoints)")
    return out


def execute(cfg) -> dict:
    """Do one run and return its metrics (also written to <run dir>/metrics.json)."""
    final = preflight(cfg)
    if (final / "metrics.json").exists() and not cfg.overwrite:
        metrics = json.loads((final / "metrics.json").read_text())
        if metrics.get("status") == "ok":
            if _results_key(OmegaConf.load(final / "config.yaml")) != _results_key(cfg):
                raise ValueError(
                    f"{final} holds a finished run made with another config (profile "
                    f"{metrics.get('profile')!r}, this one {cfg.profile.name!r}); pass "
                    f"overwrite=true to replace it, or results_dir=PATH to keep both")
            log.info("already done: %s (overwrite=true to redo)", final)
            return metrics
    torch.set_num_threads(cfg.threads or os.cpu_count() or 1)
    torch.manual_seed(cfg.seed)
    device = resolve_device(cfg.device)
    sizes = derived_sizes(cfg)
    domain = build_domain(cfg.env.name, OmegaConf.to_container(cfg.env.physics), cfg.noise)
    entry = MODELS.get(cfg.model.name)
    metrics: dict = {"model": cfg.model.name, "env": cfg.env.name, "noise": float(cfg.noise),
                     "seed": int(cfg.seed), "profile": cfg.profile.name, "status": "ok",
                     "reason": None, **{k: None for k in METRIC_KEYS},
                     "train_seconds": 0.0, "plan_seconds": 0.0, "data_seconds": 0.0,
                     "versions": versions(), "sizes": sizes.__dict__}
    model = build_model(cfg, domain, device)   # raises on bad model.params: before any write
    stage = final.with_name(final.name + ".partial")
    resume = _resume_state(stage, cfg)
    if resume is None and stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True, exist_ok=True)
    atomic_write_text(stage / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    generator = torch.Generator().manual_seed(cfg.seed)
    history: list = []
    test_set = episode = trace = None
    try:
        if entry.learned:
            t0 = time.perf_counter()
            cache = Path(cfg.results_dir) / "cache"
            train_set = load_or_generate(domain, sizes.n_train, cfg.seed, "train", cache)
            test_set = load_or_generate(domain, sizes.n_test, cfg.seed, "test", cache)
            metrics["data_seconds"] = time.perf_counter() - t0
            result = train(model, train_set, epochs=cfg.profile.epochs,
                           batch_size=cfg.profile.batch_size, lr=cfg.profile.lr,
                           weight_decay=cfg.profile.weight_decay, device=device,
                           generator=generator, progress=cfg.progress,
                           checkpoint_every=cfg.checkpoint_every, resume=resume,
                           save_state=lambda state: save_checkpoint(stage / "checkpoint.pt", state))
            history = result.history
            metrics["train_seconds"] = result.seconds
            metrics["train_terms"] = {k: v for k, v in history[-1].items()
                                      if k not in ("epoch", "seconds")} if history else {}
            metrics.update(prediction_losses(model, test_set, device))
            metrics["latent_r2"] = linear_r2(latent_means(model, test_set, device), torch.as_tensor(
                domain.regression_features(test_set.s.numpy())))  # (cos, sin) for angles
            save_checkpoint(stage / "checkpoint.pt", result.final_state)
        plan_metrics, episode, trace = _plan(cfg, domain, entry, model, sizes, generator, device)
        metrics.update(plan_metrics)
    except TrainingDiverged as err:
        metrics.update(status="failed", reason=str(err), failed_epoch=err.epoch,
                       last_finite_terms=err.last_terms)
        history = err.history
    if cfg.record:
        metrics["files"] = record_run(stage, cfg=cfg, domain=domain, model=model, test_set=test_set,
                                      episode=episode, trace=trace, history=history)
    atomic_write_text(stage / "train_log.csv", history_csv(history))
    atomic_write_json(stage / "metrics.json", metrics)
    if final.exists():
        shutil.rmtree(final)
    os.replace(stage, final)
    return metrics


class CheckpointError(ValueError):
    """A checkpoint file cannot be read (truncated, altered, or not a checkpoint)."""


def save_checkpoint(path: Path, state: dict) -> None:
    atomic_write(path, lambda tmp: torch.save(state, tmp))


def load_checkpoint(path: Path) -> dict:
    """A checkpoint written by save_checkpoint; tensors and plain containers only (no code)."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - zip, pickle and EOF errors all mean "unreadable"
        raise CheckpointError(f"checkpoint {str(path)!r} is unreadable ({type(err).__name__}: "
                              f"{str(err).splitlines()[0] if str(err) else 'no detail'}); delete "
                              f"it, or pass bad_checkpoint=restart to start the run afresh") from None


def _results_key(cfg) -> str:
    """The part of the config that determines a run's results (not threads, progress, ...)."""
    return OmegaConf.to_yaml(OmegaConf.masked_copy(cfg, ["model", "env", "profile", "plan",
                                                         "noise", "seed"]), resolve=True)


def _resume_state(stage: Path, cfg) -> dict | None:
    """The training state to resume from: a killed run's last checkpoint, if it is this run's."""
    ckpt, conf = stage / "checkpoint.pt", stage / "config.yaml"
    if not (ckpt.exists() and conf.exists()):
        return None
    if _results_key(OmegaConf.load(conf)) != _results_key(cfg):
        log.info("discarding %s: it was started with another config", stage)
        return None
    try:
        state = load_checkpoint(ckpt)
    except CheckpointError:
        if cfg.bad_checkpoint == "restart":
            log.warning("unreadable checkpoint %s: starting the run afresh", ckpt)
            return None
        raise
    return state if state.get("epoch", 0) <= cfg.profile.epochs else None


def plan_episode(cfg, domain, entry, model, generator, device, progress=None):
    """The run's planning episodes: (EpisodeResult, the policy's trace). Deterministic given the
    seed and the generator's state (the iLQR's random initial actions)."""
    sizes = derived_sizes(cfg)
    rng = np.random.default_rng([cfg.seed, 7])  # the real system's noise and the task draw
    start, goal = domain.start_goal(rng, cfg.plan.episodes)
    policy = entry.make_policy(domain, model, cfg.plan, sizes.mpc_horizon, cfg.profile.ilqr_iters,
                               generator, device)
    # iLQR works on tiny matrices: extra threads only add synchronisation (measured: 1 thread
    # is faster and much steadier than 2 on a shared 2-core machine)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        episode = run_episodes(domain, policy, start, goal, sizes.T, rng, progress=progress)
    finally:
        torch.set_num_threads(threads)
    return episode, getattr(policy, "trace", {"state": [], "plan": []})


def _plan(cfg, domain, entry, model, sizes, generator, device):
    t0 = time.perf_counter()
    with tqdm(total=sizes.T, desc="plan", unit="step", disable=None if cfg.progress else True,
              leave=False) as bar:
        ep, trace = plan_episode(cfg, domain, entry, model, generator, device, progress=bar)
    metrics = {"plan_loss": float(ep.plan_loss.mean()), "success": float(ep.success.mean()),
               "plan_seconds": time.perf_counter() - t0,
               "episodes": {"plan_loss": ep.plan_loss.tolist(), "success": ep.success.tolist(),
                            "start": ep.states[0].tolist(), "goal": ep.goal.tolist(),
                            "final_state": ep.states[-1].tolist()}}
    return metrics, ep, trace
