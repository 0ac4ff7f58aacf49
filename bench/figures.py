"""Figures built from the runs that exist: figure3_<env>.png, the paper's Figure 3 per domain.

Figure 3 shows, per model and noise level, the latent map (encoder means of a lattice of true
states, coloured by the true state) and a predicted trajectory. Each cell here is re-encoded
from the run's checkpoint (the lowest seed that has one), so the figure needs no recording.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

from bench import rundirs
from bench.io import atomic_write

log = logging.getLogger(__name__)

FIGURE3_MODELS = ("e2c", "rce")    # the paper's rows (b) E2C and (c) RCE
CELL_INCHES, DPI = 3.2, 100
PROBE_SEED, PROBE_STEPS, PROBE_HOLD = 3, 24, 4


def figure_runs(results_dir: Path, env: str, profile: str | None = None,
                models=FIGURE3_MODELS) -> list[rundirs.RunFolder]:
    """The finished runs of `models` on env, of one profile: `profile`, else the only profile
    there is (ValueError naming them where there are several)."""
    folders = [f for f in rundirs.run_folders(results_dir, env=env, profile=profile)
               if f.model in models]
    profiles = sorted({f.profile for f in folders})
    if len(profiles) > 1:
        raise ValueError(f"runs of several profiles exist for {env} under {results_dir}: "
                         f"{', '.join(profiles)}; choose one with profile=NAME")
    return folders


def noise_levels(folders: list[rundirs.RunFolder]) -> list[float]:
    """Every noise level with a run (none: [0.0])."""
    return sorted({f.noise for f in folders}) or [0.0]


def cell_run(folders: list[rundirs.RunFolder], model: str, noise: float) -> Path | None:
    """The lowest seed of (model, noise) whose run directory holds a checkpoint and config."""
    seeds = [(f.seed, f.path) for f in folders if f.model == model and f.noise == noise
             and rundirs.has_checkpoint(f.path) and rundirs.has_config(f.path)]
    return min(seeds)[1] if seeds else None


def probe_trajectory(domain, map_states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A fixed random trajectory for the "predicted trajectory" of each cell (the paper's
    Figure 3a right): from the map state nearest the middle of the map, PROBE_STEPS noise-free
    true steps of uniform random actions, each held PROBE_HOLD steps so the path travels.
    Returns (states [T+1, 1, ds], actions [T, 1, du])."""
    rng = np.random.default_rng(PROBE_SEED)
    middle = map_states.mean(axis=0)
    s = map_states[np.argmin(((map_states - middle) ** 2).sum(axis=1))][None]   # [1, ds]
    states, actions = [s], []
    u = domain.sample_actions(rng, 1)
    for t in range(PROBE_STEPS):
        if t % PROBE_HOLD == 0:
            u = domain.sample_actions(rng, 1)
        s = domain.true_step(s, u)
        states.append(s)
        actions.append(u)
    return np.stack(states), np.stack(actions)


@torch.no_grad()
def probe_latents(model, domain, states: np.ndarray,
                  actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(encoded [T+1, n_z], predicted [T+1, n_z]) along a true trajectory: the encoder means of
    its observations, and the model's open-loop rollout z_{t+1} = step(z_t, u_t) from the first."""
    from bench.recording import true_trajectory_obs, encode_observations

    obs = true_trajectory_obs(domain, states)[:, 0]                          # [T+1, C, H, W]
    encoded = encode_observations(model, obs)
    z = torch.as_tensor(encoded[:1], dtype=torch.float32)
    predicted = [z]
    for u in actions:
        z = model.step(z, torch.as_tensor(u, dtype=torch.float32))
        predicted.append(z)
    return encoded, torch.cat(predicted).double().numpy()


def _draw_cell(ax, run_dir: Path) -> str:
    """One cell: the run's latent map, its encoded probe trajectory and the model's prediction
    of it. Returns the cell's caption."""
    from bench.recording import (PLANNED_RGB, Projection, frame_limits, mpl_rgb, encode_states,
                                 map_colors, map_states)
    from bench.replay import load_run

    run = load_run(run_dir)
    states = map_states(run.domain)
    latents = encode_states(run.model, run.domain, states)
    proj = Projection.fit(latents, dims=2)
    pts = proj(latents)
    keep = np.isfinite(pts).all(axis=1)
    ax.scatter(pts[keep, 0], pts[keep, 1], c=map_colors(run.domain, states)[keep], s=5,
               linewidths=0)
    p_states, p_actions = probe_trajectory(run.domain, states)
    encoded, predicted = probe_latents(run.model, run.domain, p_states, p_actions)
    enc, pred = proj(encoded), proj(predicted)
    ax.plot(enc[:, 0], enc[:, 1], color="black", lw=1.4, marker=".", ms=3, label="encoded")
    ax.plot(pred[:, 0], pred[:, 1], color=mpl_rgb(PLANNED_RGB), lw=1.3, ls="--", label="predicted")
    frame_limits(ax, [pts[keep], enc])   # a prediction that runs off is cut at the map's frame
    caption = f"seed {int(run.cfg.seed)}"
    m = rundirs.read_metrics(run_dir)
    if m is not None:
        try:
            caption += f" · plan {m['plan_loss']:.2f} · success {100 * m['success']:.0f}%"
        except (KeyError, TypeError):
            pass
    if proj.is_pca:
        caption += f" · PCA {100 * proj.explained:.0f}%"
    return caption


def _draw_missing(ax, why: str = "missing") -> None:
    ax.text(0.5, 0.5, why, ha="center", va="center", transform=ax.transAxes, fontsize=12,
            color="0.45")
    ax.set_facecolor("0.95")


def figure3(results_dir: Path, env: str, out: Path | None = None,
            profile: str | None = None) -> Path:
    """results/figures/figure3_<env>.png: rows E2C, RCE; one column per noise level with runs.

    A cell is the lowest seed with a checkpoint, re-encoded (the map: its lattice of true
    states, coloured like the recordings; black: the encoded probe trajectory; dashed: the
    model's open-loop prediction of it from its first latent). A cell with no such run is
    drawn empty and labelled "missing". The runs are of one profile (figure_runs).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    results_dir = Path(results_dir)
    out = Path(out) if out is not None else results_dir / "figures" / f"figure3_{env}.png"
    folders = figure_runs(results_dir, env, profile)
    levels = noise_levels(folders)
    rows = len(FIGURE3_MODELS)
    fig = Figure(figsize=(CELL_INCHES * len(levels) + 0.6, CELL_INCHES * rows + 0.5), dpi=DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, len(levels), squeeze=False)
    for i, model in enumerate(FIGURE3_MODELS):
        for j, noise in enumerate(levels):
            ax = axes[i, j]
            ax.set_xticks([])
            ax.set_yticks([])
            run_dir = cell_run(folders, model, noise)
            if run_dir is None:
                _draw_missing(ax)
                caption = "no run with a checkpoint"
            else:
                try:
                    caption = _draw_cell(ax, run_dir)
                except Exception as err:  # noqa: BLE001 - one bad run must not sink the figure
                    log.warning("figure3: cannot draw %s: %s", run_dir, err)
                    _draw_missing(ax, "missing\n(unreadable run)")
                    caption = type(err).__name__
            ax.set_xlabel(caption, fontsize=7)
            if i == 0:
                ax.set_title(f"noise σ = {noise:g}", fontsize=10)
            if j == 0:
                ax.set_ylabel(model.upper(), fontsize=11)
    handles, labels = axes[-1, -1].get_legend_handles_labels()
    if not handles:
        for ax in axes.flat:
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                break
    if handles:
        fig.legend(handles[:2], labels[:2], loc="lower right", fontsize=7, ncol=2)
    fig.suptitle(f"Latent maps on {env} (cf. the paper's Figure 3)", fontsize=11)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    atomic_write(out, lambda tmp: fig.savefig(tmp, format="png", dpi=DPI))
    return out
