"""The one trainer: it only calls `model.begin_epoch` and `model.loss(batch) -> (loss, terms)`."""
from __future__ import annotations

import csv
import io
import logging
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

import torch
from tqdm.auto import tqdm

from bench.data import Dataset
from rce.latent import LatentModel

log = logging.getLogger(__name__)


class TrainingDiverged(RuntimeError):
    """The loss became NaN or Inf; carries the epoch and the last finite loss terms."""

    def __init__(self, epoch: int, last_terms: dict[str, float] | None, history: list | None = None):
        self.epoch = epoch
        self.last_terms = last_terms
        self.history = history or []
        super().__init__(f"loss is not finite at epoch {epoch}; last finite terms: {last_terms}")


@dataclass(frozen=True)
class BlurCurriculum:
    """Coarse-to-fine training images: x and x_next blurred by a Gaussian of `sigma` px at the
    first epoch, the blur shrinking linearly to none (sharp images) at epoch `epochs`.

    Why (planar; README, Design notes): the agent is 4 lit pixels, so an MLP encoder starts as
    a random lookup table of positions, and maps learned from it fold (latent_r2 0.1-0.5). A
    blurred agent overlaps its neighbouring positions, so the coarse layout is learned first.
    Measured at profile quick, noise 0, 5 seeds: it helps RCE (recon 9.6 -> 7.4, planning loss
    618 -> 257) and not E2C; most maps still fold. Held-out metrics and planning always see the
    sharp images.
    """

    sigma: float = 0.0
    epochs: int = 0

    def sigma_at(self, epoch: int) -> float:
        if self.sigma <= 0.0 or self.epochs <= 0:
            return 0.0
        return self.sigma * max(0.0, 1.0 - epoch / self.epochs)

    def apply(self, batch: dict[str, torch.Tensor], epoch: int) -> dict[str, torch.Tensor]:
        sigma = self.sigma_at(epoch)
        if sigma <= 0.0:
            return batch
        x, x_next = gaussian_blur(torch.stack([batch["x"], batch["x_next"]]), sigma)  # one call
        return {**batch, "x": x, "x_next": x_next}


def gaussian_blur(images: torch.Tensor, sigma: float) -> torch.Tensor:
    """Each frame of images [..., C, H, W] (float, in [0, 1]) convolved with a normalised
    Gaussian of std `sigma` px (separable, radius ceil(3 sigma), zero padding: the arena's
    outside is dark), clamped to [0, 1]."""
    radius = max(1, math.ceil(3.0 * sigma))
    offsets = torch.arange(-radius, radius + 1, dtype=images.dtype, device=images.device)
    kernel = torch.exp(-0.5 * (offsets / sigma) ** 2)
    kernel = kernel / kernel.sum()
    shape = images.shape
    flat = images.reshape(-1, 1, *shape[-2:])                            # every frame a channel-1 image
    flat = torch.nn.functional.conv2d(flat, kernel.view(1, 1, 1, -1), padding=(0, radius))
    flat = torch.nn.functional.conv2d(flat, kernel.view(1, 1, -1, 1), padding=(radius, 0))
    return flat.reshape(shape).clamp_(0.0, 1.0)


def format_seconds(seconds: float) -> str:
    """2h05m, 4m12s, 37s: a duration as a progress line shows it."""
    seconds = max(0.0, float(seconds))
    if seconds >= 3600:
        return f"{int(seconds // 3600)}h{int(seconds % 3600 // 60):02d}m"
    if seconds >= 60:
        return f"{int(seconds // 60)}m{int(seconds % 60):02d}s"
    return f"{seconds:.0f}s"


class TrainProgress:
    """A training loop's progress, counted in batches, so that an ETA exists from the first
    batches and not only after the first epoch (a cart-pole epoch takes minutes on 2 CPUs).

    On a terminal (and with progress on) a tqdm bar; without one, a log line at most every
    `interval` seconds: epoch, batch, running loss, elapsed, ETA. The running loss is read from
    the device only when a line is written.
    """

    interval = 60.0          # seconds between log lines without a terminal

    def __init__(self, desc: str, epochs: int, batches_per_epoch: int, first_epoch: int = 0,
                 progress: bool = True):
        self.desc, self.epochs, self.per_epoch = desc, epochs, max(1, batches_per_epoch)
        self.total = epochs * self.per_epoch
        self.done = self.done_at_start = first_epoch * self.per_epoch
        self.bar = tqdm(total=self.total, initial=self.done, desc=desc, unit="batch",
                        disable=None if progress else True, leave=False)
        self.start = self.last_line = time.perf_counter()

    def eta(self, now: float) -> float | None:
        done = self.done - self.done_at_start
        if done <= 0:
            return None
        return (self.total - self.done) * (now - self.start) / done

    def batch(self, epoch: int, running_loss: Callable[[], float]) -> None:
        """One batch of `epoch` done; running_loss() gives the epoch's mean loss so far."""
        self.done += 1
        if not self.bar.disable:
            self.bar.update(1)
            return
        now = time.perf_counter()
        if now - self.last_line >= self.interval:
            self.last_line = now
            self.line(epoch, running_loss(), now)

    def line(self, epoch: int, loss: float, now: float | None = None) -> None:
        now = time.perf_counter() if now is None else now
        eta = self.eta(now)
        batch = self.done - epoch * self.per_epoch
        log.info("%s: epoch %d/%d batch %d/%d loss %.3f elapsed %s ETA %s", self.desc,
                 epoch + 1, self.epochs, batch, self.per_epoch, loss,
                 format_seconds(now - self.start), "?" if eta is None else format_seconds(eta))

    def epoch_end(self, epoch: int, loss: float) -> None:
        if not self.bar.disable:
            self.bar.set_postfix(epoch=f"{epoch + 1}/{self.epochs}", loss=f"{loss:.2f}")
        elif epoch + 1 == self.epochs:
            self.line(epoch, loss)

    def close(self) -> None:
        self.bar.close()


@dataclass
class TrainResult:
    history: list[dict[str, float]] = field(default_factory=list)  # one row per epoch
    seconds: float = 0.0
    final_state: dict | None = None                                # training_state() at the end


def train(model: LatentModel, data: Dataset, *, epochs: int, batch_size: int, lr: float,
          weight_decay: float, device: torch.device, generator: torch.Generator,
          progress: bool = True, checkpoint_every: int = 0,
          save_state: Callable[[dict], None] | None = None,
          resume: dict | None = None, curriculum: BlurCurriculum = BlurCurriculum(),
          precision: str = "fp32") -> TrainResult:
    """Adam on the mean loss over shuffled mini-batches; returns per-epoch mean loss terms.

    Every `checkpoint_every` epochs (0: never) `save_state` gets the full training state: model,
    optimizer, the data-order generator's and torch's global RNG states (the reparameterization
    noise), the history and the elapsed time. Passing that state back as `resume` continues the
    run exactly where it stopped: on the CPU the result is bit-identical to an uninterrupted run.
    `curriculum` blurs the training batches of the first epochs (BlurCurriculum). precision
    bf16: the networks' matmuls and convolutions in bf16 under autocast, everything else fp32
    (rce.latent.LatentModel.forward_net); the model leaves in fp32 for evaluation and planning.
    """
    opt = make_optimizer(model.parameters(), lr=lr, weight_decay=weight_decay, device=device)
    data = data.resident(device)
    n = len(data)
    result = TrainResult()
    first_epoch, elapsed_before = 0, 0.0
    if resume is not None:
        model.load_state_dict(resume["model"])
        opt.load_state_dict(resume["optimizer"])
        generator.set_state(resume["generator"])
        torch.set_rng_state(resume["torch_rng"])
        result.history = [dict(row) for row in resume["history"]]
        first_epoch, elapsed_before = int(resume["epoch"]), float(resume["seconds"])
        log.info("resuming training at epoch %d/%d", first_epoch, epochs)
    start = time.perf_counter() - elapsed_before
    model.train()
    meter = TrainProgress("train", epochs, math.ceil(n / batch_size), first_epoch, progress)
    try:
        with mixed_precision(model, precision):
            _epochs(model, opt, data, generator, result, meter, epochs=epochs,
                    first_epoch=first_epoch, batch_size=batch_size, device=device, start=start,
                    checkpoint_every=checkpoint_every, save_state=save_state,
                    curriculum=curriculum)
    finally:
        meter.close()
    result.seconds = time.perf_counter() - start
    result.final_state = training_state(model, opt, generator, result.history, epochs, result.seconds)
    model.eval()
    return result


@contextmanager
def mixed_precision(model: LatentModel, precision: str):
    """The model's networks under autocast for the block (precision bf16), fp32 after it."""
    model.autocast_dtype = torch.bfloat16 if precision == "bf16" else None
    try:
        yield
    finally:
        model.autocast_dtype = None


def _epochs(model, opt, data, generator, result, meter, *, epochs, first_epoch, batch_size, device,
            start, checkpoint_every, save_state, curriculum) -> None:
    """The epochs first_epoch .. epochs-1 of `train`, appending to result.history."""
    n = len(data)
    for epoch in range(first_epoch, epochs):
        model.begin_epoch(epoch, epochs)
        order = torch.randperm(n, generator=generator)
        sums: dict[str, torch.Tensor] = {}
        n_batches = 0
        for lo in range(0, n, batch_size):
            batch = curriculum.apply(data.batch(order[lo : lo + batch_size], device), epoch)
            loss, terms = train_step(model.loss, opt, batch)
            for k, v in {"loss": loss, **terms}.items():
                sums[k] = sums.get(k, 0.0) + v.detach()
            n_batches += 1
            meter.batch(epoch, lambda: float(sums["loss"]) / n_batches)
        row = {k: float(v) / n_batches for k, v in sums.items()}  # one host sync per epoch
        if not all(math.isfinite(v) for v in row.values()):
            raise TrainingDiverged(epoch, result.history[-1] if result.history else None,
                                   result.history)
        row = {"epoch": epoch, **row, "seconds": time.perf_counter() - start}
        result.history.append(row)
        meter.epoch_end(epoch, row["loss"])
        if save_state is not None and checkpoint_every > 0 and (epoch + 1) % checkpoint_every == 0:
            save_state(training_state(model, opt, generator, result.history, epoch + 1, row["seconds"]))


def make_optimizer(params, *, lr: float, weight_decay: float, device: torch.device) -> torch.optim.Adam:
    """Adam, fused into one kernel for the whole update on CPU and CUDA: the default per-tensor
    loop took a third of a planar step at batch 128 (measured on 1 thread: 3.6 ms -> 1.4 ms).
    Adam is elementwise, so on parameters stacked over seeds (bench.parallel) it is each seed's
    own Adam."""
    return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay,
                            fused=device.type in ("cpu", "cuda"))


def train_step(loss_fn: Callable, opt: torch.optim.Optimizer, batch) -> tuple[torch.Tensor, dict]:
    """One optimizer step on `loss_fn(batch) -> (loss, terms)`: the unit `rce-bench perf` times."""
    loss, terms = loss_fn(batch)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss, terms


def training_state(model, opt, generator, history, epoch: int, seconds: float) -> dict:
    """Everything needed to continue training; loadable with torch.load(weights_only=True)."""
    return {"model": model.state_dict(), "optimizer": opt.state_dict(),
            "generator": generator.get_state(), "torch_rng": torch.get_rng_state(),
            "history": [dict(r) for r in history], "epoch": int(epoch), "seconds": float(seconds)}


def history_csv(history: list[dict[str, float]]) -> str:
    if not history:
        return "epoch,loss\n"
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(history[0]))
    writer.writeheader()
    writer.writerows(history)
    return buf.getvalue()
