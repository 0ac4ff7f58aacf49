"""A finished run rebuilt from its folder, and re-planned (`rce-bench record`, `view`, `diagnose`
and Figure 3 call it from bench.cli).

The run's config comes back through bench.runs.rundirs.load_config (the one way to read a run
back), its weights through bench.runs.rundirs.load_checkpoint.
"""
from __future__ import annotations

import csv
import logging
from dataclasses import dataclass
from pathlib import Path

import torch

from bench.runs import rundirs
from bench.config import InputError, derived_sizes
from bench.domains.base import Domain
from bench.learn.models import MODELS, build_parts
from bench.metrics.latent_maps import map_cell
from bench.runs.recording import record_run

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


class RunFolderError(InputError):
    """A folder that is not a finished run (no config.yaml, no checkpoint, an unreadable one)."""


def load_run(path: Path, device: str | torch.device = "cpu") -> LoadedRun:
    """Rebuild a run from config.yaml and checkpoint.pt; RunFolderError when it is not a run
    dir or its checkpoint is missing or unreadable."""
    from omegaconf.errors import OmegaConfBaseException

    path = Path(path).resolve()
    if not path.is_dir() or not rundirs.has_config(path):
        raise RunFolderError(f"{str(path)!r} is not a run directory (no config.yaml); a run "
                         f"directory is results/runs/<profile>/<env>/<model>/noise=<level>/seed=<s>/")
    try:
        cfg = rundirs.load_config(path)
        entry, domain, model = build_parts(cfg, torch.device(device))
    except (OmegaConfBaseException, ValueError, KeyError, OSError) as err:
        raise RunFolderError(f"cannot rebuild the run in {str(path)!r} from its config.yaml: "
                         f"{err}") from None
    checkpoint = None
    if entry.learned:
        if not rundirs.has_checkpoint(path):
            raise RunFolderError(f"{str(path)!r} has no checkpoint.pt (the run failed or is not "
                             f"finished); rerun it with `rce-bench run ...`")
        try:
            checkpoint = rundirs.load_checkpoint(path, map_location=torch.device(device))
            model.load_state_dict(checkpoint["model"])
        except Exception as err:  # noqa: BLE001 - torch raises many types for a damaged file
            first_line = str(err).splitlines()[0] if str(err) else ""
            raise RunFolderError(f"checkpoint {str(rundirs.checkpoint_path(path))!r} is unreadable or "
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
    if run.model is not None and not rundirs.has_map_cell(run.path):
        rundirs.write_map_cell(run.path, map_cell(run.model, run.domain))   # Figure 3's cell
    return files, episode
