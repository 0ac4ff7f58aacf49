"""Several seeds of one (model, env, noise) trained in one process (`train.parallel_seeds=N`).

The N models' parameters are stacked along a new first axis (torch.func.stack_module_state)
and the loss is vmapped over them, so each network layer is one batched matmul over the seeds
instead of N small ones, and one fused Adam step updates all of them. Each seed keeps what a
sequential run of it has: its own initial weights (the caller builds each model after
torch.manual_seed(seed), as bench.runner does), its own dataset and its own data order (its own
generator); Adam and weight decay are elementwise, so the stacked optimizer is each seed's own
Adam. Only the reparameterization noise differs: vmap draws it independently per seed
(randomness="different") from the process's RNG, so a seed's result matches a sequential run of
it in distribution, not bit for bit (tests/test_parallel.py checks both: with the noise switched
off the parameters match a sequential run's; with it, the seeds' noise is independent).
"""
from __future__ import annotations

import copy
import logging
import math
import time
from typing import Callable, Sequence

import torch
from torch import Tensor, nn
from torch.func import functional_call, stack_module_state, vmap

from bench.data import Dataset, as_float_images
from bench.train import (BlurCurriculum, TrainingDiverged, TrainProgress, TrainResult,
                         make_optimizer, mixed_precision)
from rce.latent import LatentModel

log = logging.getLogger(__name__)


class _Loss(nn.Module):
    """model.loss as a module's forward, for functional_call (which calls forward)."""

    def __init__(self, model: LatentModel):
        super().__init__()
        self.model = model

    def forward(self, batch: dict[str, Tensor]):
        return self.model.loss(batch)


class SeedStack:
    """N models' parameters stacked on a new first axis, their loss vmapped, one fused Adam.

    Linear weights are stored transposed ([S, in, out], contiguous) and handed to the modules as
    transposed views: the vmapped matmul's weight gradient then comes out in the parameter's
    own layout. Stored as [S, out, in], every step paid a layout copy of each weight gradient
    (autograd's) or of each weight (fused Adam's): 12 ms of a 50 ms five-seed planar step."""

    def __init__(self, models: Sequence[LatentModel], *, lr: float, weight_decay: float,
                 device: torch.device):
        self.names = [name for name, _ in models[0].named_parameters()]
        params, buffers = stack_module_state(list(models))    # {name: [S, ...]}
        self.transposed = {k for k, v in params.items() if v.ndim == 3}
        self.params = {k: (v.detach().transpose(1, 2) if k in self.transposed else v.detach())
                       .contiguous().to(device).requires_grad_(True) for k, v in params.items()}
        self.buffers = {k: v.to(device) for k, v in buffers.items()}
        self.base = _Loss(copy.deepcopy(models[0]).to("meta"))
        transposed = self.transposed

        def loss_one(p, b, batch):
            p = {f"model.{k}": (v.transpose(-1, -2) if k in transposed else v) for k, v in p.items()}
            return functional_call(self.base, (p, {f"model.{k}": v for k, v in b.items()}), (batch,))

        self.loss = vmap(loss_one, in_dims=(0, 0, 0), randomness="different")
        self.opt = make_optimizer([self.params[k] for k in self.names], lr=lr,
                                  weight_decay=weight_decay, device=device)

    def begin_epoch(self, epoch: int, n_epochs: int) -> None:
        self.base.model.begin_epoch(epoch, n_epochs)

    def step(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        """One Adam step of every seed on its batch (tensors [S, B, ...]): loss [S], terms [S]."""
        loss, terms = self.loss(self.params, self.buffers, batch)
        self.opt.zero_grad(set_to_none=True)
        loss.sum().backward()                                 # seed i's gradients: d loss_i
        self.opt.step()
        return loss, terms

    def _layout(self, name: str, t: Tensor) -> Tensor:
        """One seed's slice of a stored tensor in the module's own layout."""
        return t.transpose(0, 1).contiguous() if name in self.transposed else t.clone()

    def seed_params(self, i: int) -> dict[str, Tensor]:
        return {k: self._layout(k, self.params[k][i].detach()) for k in self.names}

    def seed_optimizer_state(self, i: int) -> dict:
        """Seed i's slice of the stacked Adam state: the state_dict a sequential run's Adam has."""
        full = self.opt.state_dict()
        state = {}
        for key, st in full["state"].items():
            name = self.names[key]
            state[key] = {s: (v if s == "step" else self._layout(name, v[i])) for s, v in st.items()}
        return {"state": state, "param_groups": full["param_groups"]}


def train_parallel(models: Sequence[LatentModel], datasets: Sequence[Dataset],
                   generators: Sequence[torch.Generator], *, epochs: int, batch_size: int,
                   lr: float, weight_decay: float, device: torch.device, progress: bool = True,
                   checkpoint_every: int = 0, save_state: Callable[[dict], None] | None = None,
                   resume: dict | None = None, curriculum: BlurCurriculum = BlurCurriculum(),
                   precision: str = "fp32") -> list[TrainResult | TrainingDiverged]:
    """Train models[i] on datasets[i] in the order drawn from generators[i], all at once.

    Returns one entry per seed: its TrainResult (history, seconds, final_state in the sequential
    trainer's format, so the run's checkpoint.pt is the same kind of file), or the
    TrainingDiverged of a seed whose loss stopped being finite (the other seeds go on: the
    seeds' parameters and gradients are separate). `save_state` / `resume` take the stacked
    state of all seeds (a killed group resumes exactly where it stopped).
    """
    n_seeds = len(models)
    if not (n_seeds == len(datasets) == len(generators)) or n_seeds < 1:
        raise ValueError("train_parallel needs one dataset and one generator per model")
    sizes = {len(d) for d in datasets}
    if len(sizes) != 1:
        raise ValueError(f"the seeds' datasets differ in size ({sorted(sizes)}); they must match")
    n = sizes.pop()
    stack = SeedStack(models, lr=lr, weight_decay=weight_decay, device=device)
    names, params, opt = stack.names, stack.params, stack.opt
    resident = [d.resident(device) for d in datasets]
    x = torch.stack([d.x for d in resident])                    # [S, N, C, H, W]
    u = torch.stack([d.u for d in resident])
    x_next = torch.stack([d.x_next for d in resident])
    seed_axis = torch.arange(n_seeds, device=device)[:, None]
    histories: list[list[dict]] = [[] for _ in range(n_seeds)]
    diverged: dict[int, TrainingDiverged] = {}
    first_epoch, elapsed_before = 0, 0.0
    if resume is not None:
        with torch.no_grad():
            for k in names:
                params[k].copy_(resume["params"][k])
        opt.load_state_dict(resume["optimizer"])
        for g, state in zip(generators, resume["generators"]):
            g.set_state(state)
        torch.set_rng_state(resume["torch_rng"])
        histories = [[dict(r) for r in h] for h in resume["histories"]]
        first_epoch, elapsed_before = int(resume["epoch"]), float(resume["seconds"])
        log.info("resuming %d seeds' training at epoch %d/%d", n_seeds, first_epoch, epochs)
    start = time.perf_counter() - elapsed_before
    meter = TrainProgress(f"train x{n_seeds} seeds", epochs, math.ceil(n / batch_size),
                          first_epoch, progress)
    try:
        with mixed_precision(stack.base.model, precision):
            for epoch in range(first_epoch, epochs):
                stack.begin_epoch(epoch, epochs)
                order = torch.stack([torch.randperm(n, generator=g) for g in generators]).to(device)
                sums: dict[str, Tensor] = {}
                n_batches = 0
                for lo in range(0, n, batch_size):
                    idx = order[:, lo : lo + batch_size]                 # [S, B]
                    batch = {"x": as_float_images(x[seed_axis, idx]), "u": u[seed_axis, idx],
                             "x_next": as_float_images(x_next[seed_axis, idx])}
                    loss, terms = stack.step(curriculum.apply(batch, epoch))   # [S], {name: [S]}
                    for k, v in {"loss": loss, **terms}.items():
                        sums[k] = sums.get(k, 0.0) + v.detach()
                    n_batches += 1
                    meter.batch(epoch, lambda: float(sums["loss"].mean()) / n_batches)
                seconds = time.perf_counter() - start
                means = {k: (v / n_batches).tolist() for k, v in sums.items()}  # one host sync/epoch
                for i in range(n_seeds):
                    if i in diverged:
                        continue
                    row = {k: float(v[i]) for k, v in means.items()}
                    if not all(math.isfinite(v) for v in row.values()):
                        diverged[i] = TrainingDiverged(epoch, histories[i][-1] if histories[i] else None,
                                                       histories[i])
                        log.warning("seed %d of %d: loss not finite at epoch %d", i, n_seeds, epoch)
                        continue
                    histories[i].append({"epoch": epoch, **row, "seconds": seconds})
                if len(diverged) == n_seeds:
                    break
                live = [h[-1]["loss"] for i, h in enumerate(histories) if i not in diverged and h]
                if live:
                    meter.epoch_end(epoch, sum(live) / len(live))
                if (save_state is not None and checkpoint_every > 0
                        and (epoch + 1) % checkpoint_every == 0):
                    save_state(_group_state(params, opt, generators, histories, epoch + 1,
                                            seconds))
    finally:
        meter.close()
    seconds = time.perf_counter() - start
    results: list[TrainResult | TrainingDiverged] = []
    with torch.no_grad():
        for i, model in enumerate(models):
            model.load_state_dict(stack.seed_params(i), strict=False)
            model.to(device).eval()
            if i in diverged:
                results.append(diverged[i])
                continue
            result = TrainResult(history=histories[i], seconds=seconds)
            result.final_state = {"model": model.state_dict(),
                                  "optimizer": stack.seed_optimizer_state(i),
                                  "generator": generators[i].get_state(),
                                  "torch_rng": torch.get_rng_state(),
                                  "history": [dict(r) for r in histories[i]],
                                  "epoch": int(epochs), "seconds": float(seconds)}
            results.append(result)
    return results


def _group_state(params, opt, generators, histories, epoch: int, seconds: float) -> dict:
    return {"params": {k: v.detach().clone() for k, v in params.items()},
            "optimizer": copy.deepcopy(opt.state_dict()), "generators": [g.get_state() for g in generators],
            "torch_rng": torch.get_rng_state(), "histories": [[dict(r) for r in h] for h in histories],
            "epoch": int(epoch), "seconds": float(seconds)}
