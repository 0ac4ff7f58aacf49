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
from tqdm.auto import tqdm

from bench.data import Dataset
from bench.train import TrainingDiverged, TrainResult, make_optimizer
from rce.latent import LatentModel

log = logging.getLogger(__name__)


class _Loss(nn.Module):
    """model.loss as a module's forward, for functional_call (which calls forward)."""

    def __init__(self, model: LatentModel):
        super().__init__()
        self.model = model

    def forward(self, batch: dict[str, Tensor]):
        return self.model.loss(batch)


def train_parallel(models: Sequence[LatentModel], datasets: Sequence[Dataset],
                   generators: Sequence[torch.Generator], *, epochs: int, batch_size: int,
                   lr: float, weight_decay: float, device: torch.device, progress: bool = True,
                   checkpoint_every: int = 0, save_state: Callable[[dict], None] | None = None,
                   resume: dict | None = None) -> list[TrainResult | TrainingDiverged]:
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
    names = [name for name, _ in models[0].named_parameters()]
    params, buffers = stack_module_state(list(models))        # {name: [S, ...]}, leaves
    params = {k: v.detach().to(device).requires_grad_(True) for k, v in params.items()}
    buffers = {k: v.to(device) for k, v in buffers.items()}
    base = _Loss(copy.deepcopy(models[0]).to("meta"))
    prefixed = lambda d: {f"model.{k}": v for k, v in d.items()}  # noqa: E731

    def loss_one(p, b, batch):
        return functional_call(base, (prefixed(p), prefixed(b)), (batch,))

    batched_loss = vmap(loss_one, in_dims=(0, 0, 0), randomness="different")
    opt = make_optimizer([params[k] for k in names], lr=lr, weight_decay=weight_decay, device=device)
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
    bar = tqdm(range(first_epoch, epochs), desc=f"train x{n_seeds} seeds", unit="epoch",
               initial=first_epoch, total=epochs, disable=None if progress else True, leave=False)
    for epoch in bar:
        base.model.begin_epoch(epoch, epochs)
        order = torch.stack([torch.randperm(n, generator=g) for g in generators]).to(device)
        sums: dict[str, Tensor] = {}
        n_batches = 0
        for lo in range(0, n, batch_size):
            idx = order[:, lo : lo + batch_size]                 # [S, B]
            batch = {"x": _float(x[seed_axis, idx]), "u": u[seed_axis, idx],
                     "x_next": _float(x_next[seed_axis, idx])}
            loss, terms = batched_loss(params, buffers, batch)  # [S], {name: [S]}
            opt.zero_grad(set_to_none=True)
            loss.sum().backward()                                # seed i's grads: d loss_i
            opt.step()
            for k, v in {"loss": loss, **terms}.items():
                sums[k] = sums.get(k, 0.0) + v.detach()
            n_batches += 1
        seconds = time.perf_counter() - start
        means = {k: (v / n_batches).tolist() for k, v in sums.items()}   # one host sync per epoch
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
            bar.set_postfix(loss=f"{sum(live) / len(live):.2f}")
        if save_state is not None and checkpoint_every > 0 and (epoch + 1) % checkpoint_every == 0:
            save_state(_group_state(params, opt, generators, histories, epoch + 1, seconds))
    seconds = time.perf_counter() - start
    results: list[TrainResult | TrainingDiverged] = []
    with torch.no_grad():
        for i, model in enumerate(models):
            model.load_state_dict({k: params[k][i].detach().clone() for k in names}, strict=False)
            model.to(device).eval()
            if i in diverged:
                results.append(diverged[i])
                continue
            result = TrainResult(history=histories[i], seconds=seconds)
            result.final_state = {"model": model.state_dict(),
                                  "optimizer": _seed_optimizer_state(opt, i),
                                  "generator": generators[i].get_state(),
                                  "torch_rng": torch.get_rng_state(),
                                  "history": [dict(r) for r in histories[i]],
                                  "epoch": int(epochs), "seconds": float(seconds)}
            results.append(result)
    return results


def _float(images: Tensor) -> Tensor:
    return images.float().div_(255.0) if images.dtype == torch.uint8 else images


def _group_state(params, opt, generators, histories, epoch: int, seconds: float) -> dict:
    return {"params": {k: v.detach().clone() for k, v in params.items()},
            "optimizer": copy.deepcopy(opt.state_dict()), "generators": [g.get_state() for g in generators],
            "torch_rng": torch.get_rng_state(), "histories": [[dict(r) for r in h] for h in histories],
            "epoch": int(epoch), "seconds": float(seconds)}


def _seed_optimizer_state(opt: torch.optim.Optimizer, i: int) -> dict:
    """Seed i's slice of the stacked Adam state: the state_dict a sequential run's Adam has."""
    full = opt.state_dict()
    state = {}
    for key, st in full["state"].items():
        state[key] = {name: (v if name == "step" else v[i].clone()) for name, v in st.items()}
    return {"state": state, "param_groups": full["param_groups"]}
