"""Datasets of triples (x_t, u_t, x_{t+1}) with the true states beside them, cached on disk.

Sampling (SPEC section 2): states uniformly over the domain's valid box, actions uniformly over
the action box; two-frame domains sample s_{t-1}, reach s_t with a random action, then apply
u_t. The cache key holds everything that determines the data (domain parameters, the noise as a
float, sample count, seed, split, code version), so two noise levels never share an entry.
Images are stored as uint8 (greyscale x 255) and turned into float32 per batch.
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from bench.domains.base import Domain
from bench.io import atomic_write, atomic_write_json, sha256_file, stable_hash

log = logging.getLogger(__name__)

DATA_VERSION = 1
TEST_SEED_OFFSET = 1_000_003  # the held-out split: same generator, another seed
RENDER_CHUNK = 1024
PROGRESS_SECONDS = 60.0      # at most this long between progress lines while generating
FLOAT_BUDGET_BYTES = 1 << 30  # training images kept as float32 in memory up to 1 GiB (planar: 64 MB)


@dataclass
class Dataset:
    """Tensors of one split: x, x_next uint8 [N, C, H, W]; u float32 [N, n_u]; s, s_next float64."""

    x: torch.Tensor
    u: torch.Tensor
    x_next: torch.Tensor
    s: torch.Tensor
    s_next: torch.Tensor

    def __len__(self) -> int:
        return self.u.shape[0]

    def batch(self, idx: torch.Tensor, device: torch.device) -> dict[str, torch.Tensor]:
        """Images as float32 in [0, 1] on `device` (uint8 images are converted per batch)."""
        return {"x": as_float_images(self.x[idx].to(device, non_blocking=True)),
                "u": self.u[idx].to(device, non_blocking=True),
                "x_next": as_float_images(self.x_next[idx].to(device, non_blocking=True))}

    def resident(self, device: torch.device, float_budget_bytes: int = FLOAT_BUDGET_BYTES) -> "Dataset":
        """The training tensors (x, u, x_next) moved to `device` once, so that no batch copies
        from the host; images as float32 in [0, 1] when both fit in `float_budget_bytes`
        (no per-batch conversion), else kept uint8 there. The true states stay on the host."""
        float_bytes = 2 * self.x.numel() * 4
        if float_bytes <= float_budget_bytes and self.x.dtype == torch.uint8:
            x, x_next = (as_float_images(t.to(device)) for t in (self.x, self.x_next))
        else:
            x, x_next = self.x.to(device), self.x_next.to(device)
        return Dataset(x=x, u=self.u.to(device), x_next=x_next, s=self.s, s_next=self.s_next)


def as_float_images(images: torch.Tensor) -> torch.Tensor:
    """uint8 images (x 255) as float32 in [0, 1]; float images unchanged."""
    return images.float().div_(255.0) if images.dtype == torch.uint8 else images


def to_uint8(images: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(images * 255.0), 0, 255).astype(np.uint8)


def generate(domain: Domain, n: int, seed: int) -> dict[str, np.ndarray]:
    """Sample n triples from `domain` with a generator seeded by `seed`."""
    rng = np.random.default_rng(seed)
    if domain.n_frames == 2:
        s_prev = domain.sample_states(rng, n)                           # [n, ds]
        s = domain.step(s_prev, domain.sample_actions(rng, n), rng)
    else:
        s_prev, s = None, domain.sample_states(rng, n)
    u = domain.sample_actions(rng, n)                                   # [n, du]
    s_next = domain.step(s, u, rng)
    x = np.empty((n, *domain.obs_shape), np.uint8)
    x_next = np.empty_like(x)
    t0 = last = time.perf_counter()
    for lo in range(0, n, RENDER_CHUNK):
        if time.perf_counter() - last >= PROGRESS_SECONDS:   # no terminal bar: a line a minute
            last = time.perf_counter()
            log.info("rendering: %d/%d samples, %.0f s", lo, n, last - t0)
        hi = min(n, lo + RENDER_CHUNK)
        # each state rendered once: x_t's newest frame is x_{t+1}'s oldest (domain.observe's
        # layout, frames oldest first; 3 renders per two-frame sample instead of 4)
        now, after = to_uint8(domain.render(s[lo:hi])), to_uint8(domain.render(s_next[lo:hi]))
        if s_prev is None:
            x[lo:hi], x_next[lo:hi] = now[:, None], after[:, None]
        else:
            before = to_uint8(domain.render(s_prev[lo:hi]))
            x[lo:hi], x_next[lo:hi] = np.stack([before, now], 1), np.stack([now, after], 1)
    return {"x": x, "u": u.astype(np.float32), "x_next": x_next, "s": s, "s_next": s_next}


def cache_key(domain: Domain, n: int, seed: int, split: str) -> dict:
    return {"domain": domain.name, "physics": domain.params, "noise": float(domain.noise),
            "n": int(n), "seed": int(seed), "split": split, "obs_shape": list(domain.obs_shape),
            "version": DATA_VERSION}


def load_or_generate(domain: Domain, n: int, seed: int, split: str, cache_dir: Path | None) -> Dataset:
    """The split's dataset from the cache, or generated (and cached) when absent or corrupt."""
    split_seed = seed if split == "train" else seed + TEST_SEED_OFFSET
    key = cache_key(domain, n, split_seed, split)
    if cache_dir is None:
        return _to_dataset(generate(domain, n, split_seed))
    digest = stable_hash(key)[:20]
    path = Path(cache_dir) / domain.name / f"{split}-{digest}.npz"
    meta_path = path.with_suffix(".json")
    arrays = _read_cache(path, meta_path, key)
    if arrays is None:
        log.info("generating the %s %s split: %d samples (cached in %s)", domain.name, split, n,
                 path.parent)
        t0 = time.perf_counter()
        arrays = generate(domain, n, split_seed)
        log.info("generated the %s %s split in %.0f s", domain.name, split, time.perf_counter() - t0)
        atomic_write(path, lambda tmp: _save_npz(tmp, arrays))
        atomic_write_json(meta_path, {"key": key, "sha256": sha256_file(path)})
    return _to_dataset(arrays)


def _save_npz(tmp: Path, arrays: dict[str, np.ndarray]) -> None:
    with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to a path
        np.savez(f, **arrays)


def _read_cache(path: Path, meta_path: Path, key: dict) -> dict[str, np.ndarray] | None:
    if not path.exists():
        return None
    try:
        meta = json.loads(meta_path.read_text())
        if meta.get("key") != key:
            raise ValueError("its key does not match this dataset's")
        if sha256_file(path) != meta.get("sha256"):
            raise ValueError("its checksum does not match (truncated or altered)")
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in ("x", "u", "x_next", "s", "s_next")}
    except (OSError, ValueError, KeyError) as err:
        log.warning("dataset cache %s is unusable (%s); regenerating it", path, err)
        return None


def _to_dataset(a: dict[str, np.ndarray]) -> Dataset:
    return Dataset(x=torch.from_numpy(a["x"]), u=torch.from_numpy(a["u"]),
                   x_next=torch.from_numpy(a["x_next"]), s=torch.from_numpy(a["s"]),
                   s_next=torch.from_numpy(a["s_next"]))
