"""What a run learned, as files beside its metrics: a rerun recording and a PNG of the latent map.

The latent map is the paper's Figure 3: the encoder means of a lattice of true states, coloured
by the true state, with the planning episode's executed and planned latent trajectories on top.
Both files are written offline (a rerun RecordingStream saved to disk, a matplotlib Figure on an
Agg canvas): nothing here spawns a viewer, starts a server or opens a window.

`rce-bench record` and `view` (bench.runs.replay) rebuild a finished run and call this module.
"""
from __future__ import annotations

import logging
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bench.runs import rundirs
from bench.domains.base import Domain
from bench.io import atomic_write

log = logging.getLogger(__name__)

RECORDING_FILE = "recording.rrd"
LATENT_MAP_FILE = "latent_map.png"
MAP_STATES = 1024          # lattice size asked of the domain (planar keeps its free cells: 663)
MAP_SEED = 20180409        # fallback map for domains without map_states: a fixed uniform draw
IMAGE_STRIP = 8            # test samples in the input / reconstruction / prediction strips
PNG_INCHES, PNG_DPI = 6.0, 100   # 600 x 600 px
STRIPS = ("input", "reconstruction", "next", "prediction")

# colours: 0-255 RGB; the recording is viewed on rerun's dark background, the PNG on white
EXECUTED_RGB, PLANNED_RGB = (255, 255, 255), (255, 150, 30)
START_RGB, GOAL_RGB = (60, 220, 90), (255, 60, 60)


# --- the latent map ---------------------------------------------------------------------------
def map_states(domain: Domain, n: int = MAP_STATES) -> np.ndarray:
    """The true states [N, ds] of the latent map: the domain's own lattice (`map_states`, e.g.
    planar's obstacle-free grid) where it has one, else n states drawn with a fixed seed."""
    if hasattr(domain, "map_states"):
        return np.asarray(domain.map_states(n), dtype=np.float64)
    return domain.sample_states(np.random.default_rng(MAP_SEED), n)


def map_colors(domain: Domain, s: np.ndarray) -> np.ndarray:
    """RGB [N, 3] in [0, 1] for true states s [N, ds]: the domain's `map_colors` where it has one
    (planar: row as hue, column as brightness), else the first coordinate as hue and the second
    as brightness, each scaled to the range it takes in s."""
    if hasattr(domain, "map_colors"):
        return np.clip(np.asarray(domain.map_colors(s), dtype=np.float64), 0.0, 1.0)
    import colorsys

    s = np.asarray(s, dtype=np.float64).reshape(len(s), -1)
    span = np.ptp(s, axis=0)
    frac = (s - s.min(axis=0)) / np.where(span > 0, span, 1.0)            # [N, ds] in [0, 1]
    hue = 0.8 * frac[:, 0]
    value = 0.35 + 0.65 * (frac[:, 1] if s.shape[1] > 1 else np.ones(len(s)))
    return np.array([colorsys.hsv_to_rgb(h, 0.85, v) for h, v in zip(hue, value)]).reshape(-1, 3)


def _color_note(domain: Domain) -> str:
    doc = getattr(getattr(domain, "map_colors", None), "__doc__", None)
    if doc:
        return " ".join(doc.split())
    return "first state coordinate as hue, second as brightness"


def model_device(model) -> torch.device:
    return next(model.parameters()).device


@torch.no_grad()
def encode_observations(model, x: np.ndarray, batch_size: int = 512) -> np.ndarray:
    """Encoder means [N, n_z] of observations x [N, C, H, W] (float in [0, 1])."""
    device = model_device(model)
    out = []
    for lo in range(0, len(x), batch_size):
        batch = torch.as_tensor(x[lo:lo + batch_size], dtype=torch.float32, device=device)
        out.append(model.encode(batch)[0].double().cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, model.n_z))


def encode_states(model, domain: Domain, s: np.ndarray,
                  s_prev: np.ndarray | None = None) -> np.ndarray:
    """Encoder means [N, n_z] of the observations of states s [N, ds]; two-frame domains see
    (s_prev, s), at rest (s_prev = s) when s_prev is None, as a planning episode starts."""
    prev = (s if s_prev is None else s_prev) if domain.n_frames == 2 else None
    return encode_observations(model, domain.observe(prev, s))


@dataclass
class Projection:
    """z -> (z - mean) @ basis: the identity for n <= 3 (padded to 2-D for n = 1), else PCA to 3-D
    fitted on the map's latents and applied unchanged to the trajectories."""

    mean: np.ndarray       # [n]
    basis: np.ndarray      # [n, d], d in {2, 3}
    explained: float       # fraction of the map's latent variance the d axes keep

    @classmethod
    def fit(cls, z: np.ndarray, dims: int = 3) -> "Projection":
        z = np.asarray(z, dtype=np.float64)
        n = z.shape[1]
        finite = z[np.isfinite(z).all(axis=1)]
        if n <= dims:
            basis = np.eye(n, max(n, 2))            # n = 1: (z, 0)
            return cls(np.zeros(n), basis, 1.0)
        if len(finite) < 2:
            return cls(np.zeros(n), np.eye(n, dims), 0.0)
        mean = finite.mean(axis=0)
        _, sv, vt = np.linalg.svd(finite - mean, full_matrices=False)
        var = sv**2
        return cls(mean, vt[:dims].T, float(var[:dims].sum() / max(var.sum(), 1e-300)))

    @property
    def dims(self) -> int:
        return self.basis.shape[1]

    @property
    def is_pca(self) -> bool:
        return self.basis.shape[0] > 3

    def __call__(self, z: np.ndarray) -> np.ndarray:
        return (np.asarray(z, dtype=np.float64) - self.mean) @ self.basis


@dataclass
class RunView:
    """Everything drawn for one run, already in display coordinates ([..., d], d = 2 or 3)."""

    learned: bool
    map_points: np.ndarray          # [N, d] latent map (the true-state map for non-learned)
    map_colors: np.ndarray          # [N, 3] in [0, 1]
    state_points: np.ndarray        # [N, ds'] the same states in the true-state view
    projection: Projection
    executed: np.ndarray | None     # [T+1, B, d] executed trajectory in the map's space
    plans: list[np.ndarray]         # per step [H+1, B, d] planned trajectories
    start: np.ndarray | None        # [B, d]
    goal: np.ndarray | None         # [B, d]
    state_executed: np.ndarray | None  # [T+1, B, ds'] true-state trajectory (learned: state view)
    frames: np.ndarray | None       # [T+1, C, H, W] episode 0's observations
    decoded: np.ndarray | None      # [T+1, C, H, W] their decoded encodings (learned)


def true_trajectory_obs(domain: Domain, states: np.ndarray) -> np.ndarray:
    """Observations [T+1, B, C, H, W] along true states [T+1, B, ds], as run_episodes makes them."""
    two = domain.n_frames == 2
    obs = [domain.observe(states[0] if two else None, states[0])]
    for t in range(1, len(states)):
        obs.append(domain.observe(states[t - 1] if two else None, states[t]))
    return np.stack(obs)


@torch.no_grad()
def build_view(domain: Domain, model, episode, trace: dict | None) -> RunView:
    """The map, the projection and the episode's trajectories, for a learned model or not."""
    states = map_states(domain)
    colors = map_colors(domain, states)
    learned = model is not None
    latents = encode_states(model, domain, states) if learned else states
    proj = Projection.fit(latents)
    state_proj = Projection.fit(states)
    plans = [proj(np.asarray(p)) for p in (trace or {}).get("plan", [])]
    executed = start = goal = state_exec = frames = decoded = None
    if episode is not None:
        obs = true_trajectory_obs(domain, episode.states)              # [T+1, B, C, H, W]
        frames = obs[:, 0]
        if learned:
            T1, B = obs.shape[:2]
            z = encode_observations(model, obs.reshape(T1 * B, *obs.shape[2:])).reshape(T1, B, -1)
            executed = proj(z)
            goal = proj(encode_states(model, domain, episode.goal))   # at rest, as the policy sees it
            logits = model.decode(torch.as_tensor(z[:, 0], dtype=torch.float32,
                                                  device=model_device(model)))
            decoded = torch.sigmoid(logits).cpu().numpy()
            state_exec = state_proj(episode.states)
        else:
            executed = proj(episode.states)
            goal = proj(episode.goal)
        start = executed[0]
    return RunView(learned, proj(latents), colors, state_proj(states), proj, executed, plans,
                   start, goal, state_exec, frames, decoded)


# --- image strips -----------------------------------------------------------------------------
def image_strip(images: np.ndarray) -> np.ndarray:
    """uint8 [C*H, K*(W+1)-1] of images [K, C, H, W] in [0, 1]: samples side by side (grey
    1-px gaps), a sample's frames stacked top to bottom, oldest first."""
    images = np.clip(np.nan_to_num(np.asarray(images, dtype=np.float64)), 0.0, 1.0)  # NaN: black
    K, C, H, W = images.shape
    out = np.full((C * H, K * (W + 1) - 1), 128, dtype=np.uint8)
    for k in range(K):
        out[:, k * (W + 1):k * (W + 1) + W] = np.rint(255 * images[k].reshape(C * H, W))
    return out


@torch.no_grad()
def test_strips(model, test_set, k: int = IMAGE_STRIP) -> dict[str, np.ndarray]:
    """Strips of the first k held-out samples: x_t, its reconstruction dec(mu(x_t)), x_{t+1}
    and the prediction dec(step(mu(x_t), u_t)) (sigmoid of the decoder's logits)."""
    idx = torch.arange(min(k, len(test_set)))
    b = test_set.batch(idx, model_device(model))
    z = model.encode(b["x"])[0]
    recon = torch.sigmoid(model.decode(z))
    pred = torch.sigmoid(model.decode(model.step(z, b["u"])))
    imgs = {"input": b["x"], "reconstruction": recon, "next": b["x_next"], "prediction": pred}
    return {name: image_strip(v.reshape(b["x"].shape).cpu().numpy()) for name, v in imgs.items()}


# --- the recording ----------------------------------------------------------------------------
def _rgb(colors: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(np.asarray(colors) * 255), 0, 255).astype(np.uint8)


def _finite_rows(points: np.ndarray, *others: np.ndarray):
    keep = np.isfinite(points).all(axis=1)
    return (points[keep], *(o[keep] for o in others))


def _blueprint(view: RunView, loss_keys: list[str], has_strips: bool):
    import rerun.blueprint as rrb

    map_view = rrb.Spatial3DView if view.projection.dims == 3 else rrb.Spatial2DView
    map_name = ("latent map" + (" (PCA to 3-D)" if view.projection.is_pca else "")
                if view.learned else "true-state map")
    left = [map_view(name=map_name, origin="/map")]
    if loss_keys:
        left.append(rrb.Tabs(*[rrb.TimeSeriesView(name=f"{k} (timeline: epoch)",
                                                  origin=f"/train/{k}") for k in loss_keys]))
    episode = [rrb.Spatial2DView(name="observation", origin="/episode/observation")]
    if view.learned:
        episode.append(rrb.Spatial2DView(name="decoded latent", origin="/episode/reconstruction"))
    right = []
    if view.learned:
        state_view = rrb.Spatial3DView if view.state_points.shape[1] == 3 else rrb.Spatial2DView
        right.append(state_view(name="true state", origin="/state"))
    right.append(rrb.Horizontal(*episode))
    if has_strips:
        right.append(rrb.Vertical(*[rrb.Spatial2DView(name=f"test {k}", origin=f"/images/{k}")
                                    for k in STRIPS]))
    right.append(rrb.TextDocumentView(name="run", origin="/info"))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left, row_shares=[3, 1][:len(left)]), rrb.Vertical(*right),
                       column_shares=[3, 2]),
        rrb.TimePanel(timeline="step"),
        collapse_panels=False,
    )


def _info_markdown(cfg, domain: Domain, view: RunView, episode) -> str:
    lines = [f"## {cfg.model.name} on {cfg.env.name}, noise {float(cfg.noise):g}, seed {cfg.seed}",
             "", f"- latent size n_z = {cfg.env.n_z}" if view.learned
             else "- planner on the true state",
             f"- map: {len(view.map_points)} true states; colour: {_color_note(domain)}"]
    if view.projection.is_pca:
        lines.append(f"- PCA to 3-D keeps {100 * view.projection.explained:.1f}% of the map's "
                     f"latent variance")
    if episode is not None:
        for b, (j, ok) in enumerate(zip(episode.plan_loss, episode.success)):
            outcome = "success" if ok else "no success"
            lines.append(f"- episode {b}: planning loss {float(j):.3f}, {outcome}")
    lines += ["", "White: the executed trajectory up to the time cursor; orange: the plan made at "
              "that step; green: start; red: goal. Timeline `step` scrubs the episode, `epoch` "
              "the training losses."]
    return "\n".join(lines)


def _points(d: int):
    import rerun as rr

    return rr.Points3D if d == 3 else rr.Points2D


def _strips(d: int):
    import rerun as rr

    return rr.LineStrips3D if d == 3 else rr.LineStrips2D


def write_recording(path: Path, *, cfg, domain: Domain, view: RunView, strips: dict | None,
                    history: list[dict], episode) -> None:
    """Write the run's rerun recording to `path` (a file sink; no viewer, no server).

    Entities: /map/{states,start,goal} static, /map/{executed,planned,agent} on timeline "step";
    learned models add /state/{states,executed,agent}, /episode/reconstruction and
    /images/{input,reconstruction,next,prediction}; /episode/observation on "step";
    /train/<term> scalars on timeline "epoch"; /info a text document.
    """
    import rerun as rr

    loss_keys = [k for k in (history[0] if history else {}) if k not in ("epoch", "seconds")]
    run_id = rundirs.run_id(cfg)
    # one application (so one default layout) per env and model; one recording per run
    rec = rr.RecordingStream(f"rce-bench-{cfg.env.name}-{cfg.model.name}", recording_id=run_id,
                             send_properties=False)
    rec.set_log_time_enabled(False)     # only the timelines we define: the file is reproducible
    rec.set_log_tick_enabled(False)
    rec.save(path, default_blueprint=_blueprint(view, loss_keys, strips is not None))
    try:
        d = view.projection.dims
        Points, Strips = _points(d), _strips(d)
        pts, cols = _finite_rows(view.map_points, _rgb(view.map_colors))
        rec.log("map/states", Points(pts, colors=cols, radii=rr.Radius.ui_points(3.0)), static=True)
        rec.log("info", rr.TextDocument(_info_markdown(cfg, domain, view, episode),
                                        media_type="text/markdown"), static=True)
        if view.learned:
            ds = view.state_points.shape[1]
            rec.log("state/states", _points(ds)(view.state_points, colors=_rgb(view.map_colors),
                                                 radii=rr.Radius.ui_points(3.0)), static=True)
        if strips:
            for name, img in strips.items():
                rec.log(f"images/{name}", rr.Image(img), static=True)
        if view.executed is not None:
            marker = rr.Radius.ui_points(6.0)
            rec.log("map/start", Points(view.start, colors=START_RGB, radii=marker), static=True)
            rec.log("map/goal", Points(view.goal, colors=GOAL_RGB, radii=marker), static=True)
            for t in range(len(view.executed)):
                rec.set_time("step", sequence=t)
                prefix = view.executed[: t + 1]                                  # [t+1, B, d]
                rec.log("map/executed", Strips(list(prefix.transpose(1, 0, 2)), colors=EXECUTED_RGB,
                                               radii=rr.Radius.ui_points(1.5)))
                rec.log("map/agent", Points(prefix[-1], colors=EXECUTED_RGB, radii=marker))
                if t < len(view.plans):  # no plan at the final state: the last one stays shown
                    rec.log("map/planned", Strips(list(view.plans[t].transpose(1, 0, 2)),
                                                  colors=PLANNED_RGB, radii=rr.Radius.ui_points(1.0)))
                if view.state_executed is not None:
                    sp = view.state_executed[: t + 1]
                    S = _strips(sp.shape[-1])
                    rec.log("state/executed", S(list(sp.transpose(1, 0, 2)), colors=EXECUTED_RGB,
                                                radii=rr.Radius.ui_points(1.5)))
                    rec.log("state/agent", _points(sp.shape[-1])(sp[-1], colors=EXECUTED_RGB,
                                                                 radii=marker))
                rec.log("episode/observation", rr.Image(image_strip(view.frames[t:t + 1])))
                if view.decoded is not None:
                    rec.log("episode/reconstruction", rr.Image(image_strip(view.decoded[t:t + 1])))
            rec.reset_time()
        for key in loss_keys:
            rec.log(f"train/{key}", rr.SeriesLines(names=key), static=True)
        for row in history:
            rec.set_time("epoch", sequence=int(row["epoch"]))
            for key in loss_keys:
                if key in row and np.isfinite(row[key]):
                    rec.log(f"train/{key}", rr.Scalars(float(row[key])))
        rec.flush()
    finally:
        rec.disconnect()   # closes the file sink (writes the footer) before the rename


# --- the PNG ----------------------------------------------------------------------------------
def mpl_rgb(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    return tuple(c / 255 for c in rgb)


def draw_map(ax, view: RunView, *, executed: bool = True, planned: bool = True,
             point_size: float = 9.0) -> None:
    """The latent map (2-D, or 3-D on a 3-D axes) and, optionally, the executed trajectory
    (black) and the last plan (dashed orange) of every episode, with start and goal markers."""
    pts, cols = _finite_rows(view.map_points, view.map_colors)
    d = view.projection.dims

    clip = {"axlim_clip": True} if d == 3 else {}  # 3-D lines are not clipped to the frame

    def xy(a):
        return [a[..., i] for i in range(d)]

    ax.scatter(*xy(pts), c=cols, s=point_size, linewidths=0)
    frame_limits(ax, [pts] + ([view.executed.reshape(-1, d), view.goal] if executed and view.executed
                        is not None else []))
    if executed and view.executed is not None:
        for b in range(view.executed.shape[1]):
            ax.plot(*xy(view.executed[:, b]), color="black", lw=1.6, marker=".", ms=4,
                    label="executed" if b == 0 else None, **clip)
        if planned and view.plans:
            last = view.plans[-1]
            for b in range(last.shape[1]):
                ax.plot(*xy(last[:, b]), color=mpl_rgb(PLANNED_RGB), lw=1.4, ls="--",
                        label="last plan" if b == 0 else None, **clip)
        ax.scatter(*xy(view.start), color=mpl_rgb(START_RGB), marker="^", s=70,
                   edgecolors="black", linewidths=0.6, label="start", zorder=5)
        ax.scatter(*xy(view.goal), color=mpl_rgb(GOAL_RGB), marker="*", s=150,
                   edgecolors="black", linewidths=0.6, label="goal", zorder=5)


def frame_limits(ax, parts: list[np.ndarray], margin: float = 0.08) -> None:
    """Axis limits around the map and the executed path: a plan that leaves the map is cut at
    the frame rather than shrinking the map to a dot."""
    parts = [p for p in parts if len(p)]
    pts = np.concatenate(parts) if parts else np.zeros((0, 2))
    pts = pts[np.isfinite(pts).all(axis=1)]
    if not len(pts):
        return   # nothing finite to frame (a diverged model): matplotlib's default limits
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = margin * np.maximum(hi - lo, 1e-6)
    setters = (ax.set_xlim, ax.set_ylim, getattr(ax, "set_zlim", None))
    for i in range(pts.shape[1]):
        setters[i](lo[i] - pad[i], hi[i] + pad[i])


def _axis_labels(view: RunView) -> list[str]:
    if not view.learned:
        return [f"s[{i}]" for i in range(view.projection.dims)]
    prefix = "PC" if view.projection.is_pca else "z"
    return [f"{prefix}{i + 1}" for i in range(view.projection.dims)]


def write_png(path: Path, *, cfg, view: RunView, episode) -> None:
    """The latent map with the executed and last planned trajectory, 600 x 600 px."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(PNG_INCHES, PNG_INCHES), dpi=PNG_DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d") if view.projection.dims == 3 else fig.add_subplot()
    draw_map(ax, view)
    labels = _axis_labels(view)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    if view.projection.dims == 3:
        ax.set_zlabel(labels[2])
    title = f"{cfg.model.name} · {cfg.env.name} · noise {float(cfg.noise):g} · seed {cfg.seed}"
    if episode is not None:
        title += (f"\nplanning loss {float(np.mean(episode.plan_loss)):.2f}, "
                  f"success {100 * float(np.mean(episode.success)):.0f}%")
    ax.set_title(title, fontsize=10)
    if view.executed is not None:
        ax.legend(loc="best", fontsize=8, framealpha=0.8)
    fig.savefig(path, format="png", dpi=PNG_DPI)


# --- the entry point the runner calls ---------------------------------------------------------
class ArtifactsFailed(RuntimeError):
    """Some optional files of a run could not be written; `failed` maps file -> reason."""

    def __init__(self, failed: dict[str, str], written: dict[str, str]):
        self.failed, self.written = failed, written
        super().__init__("; ".join(f"{name}: {why}" for name, why in failed.items()))


def _reason(err: BaseException) -> str:
    text = str(err).splitlines()[0] if str(err) else ""
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def record_run(out_dir: Path, *, cfg, domain: Domain, model, test_set, episode, trace,
               history) -> dict:
    """Write out_dir/recording.rrd and out_dir/latent_map.png (each atomically) for one run.

    model and test_set are None for the methods that learn nothing (oracle, random): their map
    is the true-state map and their trajectories the true states. episode may be None (a run
    whose training diverged): then only the map, the test strips and the losses are recorded.
    Returns the names of the files written, relative to out_dir. Each file is tried on its own:
    ArtifactsFailed (carrying the files written and the reasons of the others) when any fails.
    """
    out_dir = Path(out_dir)
    try:
        view = build_view(domain, model, episode, trace)
        strips = test_strips(model, test_set) if model is not None and test_set is not None else None
    except Exception as err:  # noqa: BLE001 - optional files: any failure is reported
        raise ArtifactsFailed({RECORDING_FILE: _reason(err), LATENT_MAP_FILE: _reason(err)}, {})
    history = list(history or [])
    files = {"recording": (RECORDING_FILE, lambda tmp: write_recording(
                 tmp, cfg=cfg, domain=domain, view=view, strips=strips, history=history,
                 episode=episode)),
             "latent_map": (LATENT_MAP_FILE, lambda tmp: write_png(tmp, cfg=cfg, view=view,
                                                                  episode=episode))}
    written: dict[str, str] = {}
    failed: dict[str, str] = {}
    for key, (name, write) in files.items():
        try:
            atomic_write(out_dir / name, write)
            written[key] = name
        except Exception as err:  # noqa: BLE001 - an optional file: any failure is reported
            log.debug("writing %s failed", name, exc_info=True)
            failed[name] = _reason(err)
    if failed:
        raise ArtifactsFailed(failed, written)
    return written


# --- Figure 3's cell of a run (bench.report.figures draws it; a run keeps it as map_cell.npz) ----------

PROBE_SEED, PROBE_STEPS, PROBE_HOLD = 3, 24, 4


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
    obs = true_trajectory_obs(domain, states)[:, 0]                          # [T+1, C, H, W]
    encoded = encode_observations(model, obs)
    device = model_device(model)
    z = torch.as_tensor(encoded[:1], dtype=torch.float32, device=device)
    predicted = [z]
    for u in actions:
        z = model.step(z, torch.as_tensor(u, dtype=torch.float32, device=device))
        predicted.append(z)
    return encoded, torch.cat(predicted).double().cpu().numpy()


def map_cell(model, domain) -> dict[str, np.ndarray]:
    """What a Figure 3 cell draws, for one trained model: the encoder means of the map's lattice
    of true states (latents [N, n_z]) and their colours ([N, 3]), and along the probe trajectory
    the encoded latents and the model's open-loop prediction ([T+1, n_z] each)."""
    states = map_states(domain)
    p_states, p_actions = probe_trajectory(domain, states)
    encoded, predicted = probe_latents(model, domain, p_states, p_actions)
    return {"latents": encode_states(model, domain, states), "colors": map_colors(domain, states),
            "encoded": encoded, "predicted": predicted}


# --- the rerun command line ------------------------------------------------------------------
def rerun_env() -> dict[str, str]:
    """The environment for the `rerun` processes this tool starts, analytics off.

    rerun (0.41 to 0.46) has no opt-out variable of its own: its analytics pipeline stays off when CI is
    set (or after `rerun analytics disable`, which changes the user's global config), so the
    child gets CI=1 and nothing else changes.
    """
    return {**os.environ, "CI": os.environ.get("CI", "1")}


def rerun_command(*args: str) -> list[str]:
    """The rerun CLI bundled with the installed rerun-sdk (the same version that wrote the file)."""
    return [sys.executable, "-m", "rerun_cli", *args]
