"""A finished run rebuilt from its folder, and re-planned: `rce-bench record` and `view`.

    rce-bench record <run dir>   regenerate a run's recording and PNG from its checkpoint
    rce-bench view <run dir>     open the recording in the rerun viewer (or say how to)

The run's config comes back through bench.runs.rundirs.load_config (the one way to read a run
back), its weights through bench.runs.rundirs.load_checkpoint.
"""
from __future__ import annotations

import csv
import logging
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bench.runs import rundirs
from bench.config import UsageError, compose, derived_sizes
from bench.domains import domain_of
from bench.domains.base import Domain
from bench.learn.models import MODELS, build_model
from bench.metrics.latent_maps import map_cell
from bench.runs.recording import (LATENT_MAP_FILE, RECORDING_FILE, ArtifactsFailed, record_run,
                             rerun_command, rerun_env)

log = logging.getLogger(__name__)


@dataclass
class LoadedRun:
    """A finished run rebuilt from its directory: config, domain, model (None if not learned)."""

    path: Path
    cfg: object
    domain: Domain
    model: object
    checkpoint: dict | None
    device: torch.device

    @property
    def results_root(self) -> Path:
        """The results folder the run lives in (found from its path: bench.runs.rundirs)."""
        return rundirs.results_root(self.path)


def load_run(path: Path, device: str | torch.device = "cpu") -> LoadedRun:
    """Rebuild a run from config.yaml and checkpoint.pt; UsageError when it is not a run dir
    or its checkpoint is missing or unreadable."""
    from omegaconf.errors import OmegaConfBaseException

    path = Path(path).resolve()
    if not path.is_dir() or not rundirs.has_config(path):
        raise UsageError(f"{str(path)!r} is not a run directory (no config.yaml); a run "
                         f"directory is results/runs/<profile>/<env>/<model>/noise=<level>/seed=<s>/")
    try:
        cfg = rundirs.load_config(path)
        entry = MODELS.get(cfg.model.name)
        domain = domain_of(cfg)
        model = build_model(cfg, domain, torch.device(device))
    except (OmegaConfBaseException, ValueError, KeyError, OSError) as err:
        raise UsageError(f"cannot rebuild the run in {str(path)!r} from its config.yaml: "
                         f"{err}") from None
    checkpoint = None
    if entry.learned:
        if not rundirs.has_checkpoint(path):
            raise UsageError(f"{str(path)!r} has no checkpoint.pt (the run failed or is not "
                             f"finished); rerun it with `rce-bench run ...`")
        try:
            checkpoint = rundirs.load_checkpoint(path, map_location=torch.device(device))
            model.load_state_dict(checkpoint["model"])
        except Exception as err:  # noqa: BLE001 - torch raises many types for a damaged file
            first_line = str(err).splitlines()[0] if str(err) else ""
            raise UsageError(f"checkpoint {str(rundirs.checkpoint_path(path))!r} is unreadable or "
                             f"does not fit the run's model ({type(err).__name__}: "
                             f"{first_line})") from None
        model.eval()
    return LoadedRun(path, cfg, domain, model, checkpoint, torch.device(device))


def read_history(path: Path) -> list[dict]:
    """A run's train_log.csv as the trainer's history rows (epoch int, the rest float)."""
    path = rundirs.train_log(path)
    if not path.is_file():
        return []
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                rows.append({k: int(v) if k == "epoch" else float(v) for k, v in row.items()})
            except (TypeError, ValueError):
                continue
    return rows


def planning_generator(run: LoadedRun) -> torch.Generator:
    """The run's torch.Generator as the planner found it.

    The runner seeds one generator with the run's seed, lets the trainer draw one permutation of
    the training set per epoch from it, then hands it to the policy (the iLQR's random initial
    actions). The runner saves that state in the final checkpoint (key "plan_generator", since
    2026-12-18) and it is used as it is; for a checkpoint made before, the trainer's draws are
    replayed (one permutation of the training set per epoch).
    """
    generator = torch.Generator().manual_seed(int(run.cfg.seed))
    if run.checkpoint is None:
        return generator
    if "plan_generator" in run.checkpoint:
        generator.set_state(run.checkpoint["plan_generator"].cpu())
        return generator
    n_train = derived_sizes(run.cfg).n_train
    for _ in range(int(run.checkpoint.get("epoch", run.cfg.profile.epochs))):
        torch.randperm(n_train, generator=generator)
    return generator


def replan(run: LoadedRun, generator: torch.Generator):
    """The run's planning episode again, exactly as the runner made it: (EpisodeResult, trace)."""
    from bench.planning.episodes import plan_episode
    from bench.metrics.evaluate import planning_inputs

    inputs = planning_inputs(run.cfg, run.model, lambda: held_out_set(run), run.device)
    return plan_episode(run.cfg, run.domain, MODELS.get(run.cfg.model.name), run.model,
                        generator, run.device, **inputs)


def split_set(run: LoadedRun, split: str):
    """The run's train or test split, from its results folder's cache (made again if missing)."""
    from bench.domains.data import load_or_generate

    sizes = derived_sizes(run.cfg)
    n = sizes.n_train if split == "train" else sizes.n_test
    return load_or_generate(run.domain, n, int(run.cfg.seed), split,
                            rundirs.cache_dir(run.results_root))


def held_out_set(run: LoadedRun):
    """The run's held-out split (bench.metrics.evaluate's metrics are measured on it)."""
    return split_set(run, "test")


def record_from_checkpoint(path: Path) -> tuple[dict, object]:
    """Regenerate a finished run's recording and PNG without training: (files, episode)."""
    run = load_run(path)
    held_out = held_out_set(run) if run.model is not None else None
    episode, trace = replan(run, planning_generator(run))
    files = record_run(run.path, cfg=run.cfg, domain=run.domain, model=run.model,
                       test_set=held_out, episode=episode, trace=trace,
                       history=read_history(run.path))
    if run.model is not None and rundirs.read_map_cell(run.path) is None:
        rundirs.write_map_cell(run.path, map_cell(run.model, run.domain))   # Figure 3's cell
    return files, episode


def _run_dir_from_args(args: list[str]) -> Path:
    if not args:
        raise UsageError("give a run directory (results/runs/<profile>/<env>/<model>/noise=<n>/"
                         "seed=<s>) or the run's overrides (model=rce env=planar noise=2 seed=0 ...)")
    key = args[0].partition("=")[0]
    if "=" not in args[0] or "/" in key or Path(args[0]).exists():
        # a run folder (its path has "=" in it too: noise=0/seed=0), which says everything
        if len(args) > 1:
            raise UsageError(f"{args[0]} is a run folder, which names the run alone: drop "
                             f"{' '.join(args[1:])} (or give the run's overrides instead of a folder)")
        return Path(args[0])
    return rundirs.existing_run_of(compose(args))


def cmd_record(args: list[str]) -> int:
    """`rce-bench record <run dir | overrides>`: recording.rrd and latent_map.png from the
    run's checkpoint, re-planning its episode with the same seed; no training."""
    path = _run_dir_from_args(args)
    try:
        files, episode = record_from_checkpoint(path)
    except ArtifactsFailed as err:
        print(f"rce-bench: error: could not write {' and '.join(err.failed)} in {path}: {err}",
              file=sys.stderr)
        return 1
    path = Path(path).resolve()
    note = ""
    metrics = rundirs.read_metrics(path)
    if metrics is not None:
        ran = metrics.get("plan_loss")
        now = float(np.mean(episode.plan_loss))
        if ran is not None:
            same = np.isclose(now, ran, rtol=1e-6, atol=1e-9)
            note = (f" (episode re-planned: planning loss {now:.4f}, "
                    f"{'as in the run' if same else f'the run had {ran:.4f}'})")
            if not same:
                log.warning("the re-planned episode differs from the run's: planning loss "
                            "%.6f vs %.6f", now, ran)
        if "artifacts_failed" in metrics:   # the files a run could not write now exist
            metrics.pop("artifacts_failed")
            metrics["files"] = files
            rundirs.write_metrics(path, metrics)
    print(f"wrote {path / files['recording']} and {path / files['latent_map']}{note}")
    return 0


def cmd_view(args: list[str]) -> int:
    """`rce-bench view <run dir | recording.rrd>`: the rerun viewer where there is a display,
    else the command that opens it. The viewer's own server listens on 127.0.0.1 only."""
    if len(args) != 1:
        raise UsageError("give one run directory (or a .rrd file) to view")
    target = Path(args[0])
    rrd = target if target.suffix == ".rrd" else target / RECORDING_FILE
    if not rrd.is_file():
        if target.is_dir() and rundirs.has_config(target):
            raise UsageError(f"{str(target)!r} has no {RECORDING_FILE} yet; make it with "
                             f"`rce-bench record {target}`")
        raise UsageError(f"{str(target)!r} is not a run directory or a .rrd recording")
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if not has_display:
        print(f"no display here; on a machine with one, open the recording with\n"
              f"    rerun {rrd}\n"
              f"(rerun-sdk's viewer; `rerun analytics disable` turns its usage statistics off)\n"
              f"or look at the same latent map as a picture: {rrd.parent / LATENT_MAP_FILE}")
        return 0
    command = rerun_command("--bind", "127.0.0.1", "--port", "auto", str(rrd))
    log.info("opening %s in the rerun viewer", rrd)
    return subprocess.call(command, env=rerun_env())
