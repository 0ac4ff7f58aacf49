"""Several seeds of one (model, env, noise) trained in one process (`train.parallel_seeds=N`).

The N models' parameters are stacked along a new first axis (torch.func.stack_module_state)
and the loss is vmapped over them, so each network layer is one batched matmul over the seeds
instead of N small ones, and one fused Adam step updates all of them. Each seed keeps what a
sequential run of it has: its own initial weights (the caller builds each model after
torch.manual_seed(seed), as bench.runs.runner does), its own dataset and its own data order (its own
generator); Adam and weight decay are elementwise, so the stacked optimizer is each seed's own
Adam. Only the reparameterization noise differs: vmap draws it independently per seed
(randomness="different") from the process's RNG, so a seed's result matches a sequential run of
it in distribution, not bit for bit (tests/test_parallel.py checks both: with the noise switched
off the parameters match a sequential run's; with it, the seeds' noise is independent).
"""
from __future__ import annotations

import copy
import logging
from typing import Callable, Sequence

import torch
from torch import Tensor, nn
from torch.func import functional_call, stack_module_state, vmap

from bench.domains.data import Dataset, as_float_images
from bench.learn.train import (BlurCurriculum, TrainingDiverged, TrainResult, cuda_rng_state, fit,
                         make_optimizer, restore_cuda_rng)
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
        self.base.model.start_epoch(epoch, n_epochs)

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


class Stacked:
    """The learner bench.learn.train.fit drives for N seeds at once: a SeedStack, the seeds' stacked
    datasets and their generators (each seed's own data order)."""

    def __init__(self, stack: SeedStack, datasets: Sequence[Dataset],
                 generators: Sequence[torch.Generator], device: torch.device):
        self.stack, self.generators, self.device = stack, list(generators), device
        self.n_seeds, self.net = len(self.generators), stack.base.model
        resident = [d.resident(device) for d in datasets]
        self.x = torch.stack([d.x for d in resident])                    # [S, N, C, H, W]
        self.u = torch.stack([d.u for d in resident])
        self.x_next = torch.stack([d.x_next for d in resident])
        self.n = self.x.shape[1]
        self.seed_axis = torch.arange(self.n_seeds, device=device)[:, None]

    def begin_epoch(self, epoch: int, epochs: int) -> None:
        self.stack.begin_epoch(epoch, epochs)

    def batches(self, batch_size: int):
        order = torch.stack([torch.randperm(self.n, generator=g) for g in self.generators]).to(self.device)
        for lo in range(0, self.n, batch_size):
            idx = order[:, lo : lo + batch_size]                         # [S, B]
            yield {"x": as_float_images(self.x[self.seed_axis, idx]), "u": self.u[self.seed_axis, idx],
                   "x_next": as_float_images(self.x_next[self.seed_axis, idx])}

    def step(self, batch):
        return self.stack.step(batch)                                   # [S], {name: [S]}

    def state(self, histories: list[list[dict]], epoch: int, seconds: float) -> dict:
        """The stacked state of all seeds (a killed group resumes from it)."""
        return {"params": {k: v.detach().clone() for k, v in self.stack.params.items()},
                "optimizer": copy.deepcopy(self.stack.opt.state_dict()),
                "generators": [g.get_state() for g in self.generators],
                "torch_rng": torch.get_rng_state(), **cuda_rng_state(),
                "histories": [[dict(r) for r in h] for h in histories],
                "epoch": int(epoch), "seconds": float(seconds)}

    def load(self, state: dict) -> list[list[dict]]:
        with torch.no_grad():
            for k in self.stack.names:
                self.stack.params[k].copy_(state["params"][k])
        self.stack.opt.load_state_dict(state["optimizer"])
        for g, saved in zip(self.generators, state["generators"]):
            g.set_state(saved)
        torch.set_rng_state(state["torch_rng"])
        restore_cuda_rng(state)
        return [[dict(r) for r in h] for h in state["histories"]]


def train_parallel(models: Sequence[LatentModel], datasets: Sequence[Dataset],
                   generators: Sequence[torch.Generator], *, epochs: int, batch_size: int,
                   lr: float, weight_decay: float, device: torch.device, progress: bool = True,
                   checkpoint_every: int = 0, save_state: Callable[[dict], None] | None = None,
                   resume: dict | None = None, curriculum: BlurCurriculum = BlurCurriculum(),
                   precision: str = "fp32") -> list[TrainResult | TrainingDiverged]:
    """Train models[i] on datasets[i] in the order drawn from generators[i], all at once, in
    bench.learn.train.fit's epoch loop.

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
    stack = SeedStack(models, lr=lr, weight_decay=weight_decay, device=device)
    learner = Stacked(stack, datasets, generators, device)
    histories, diverged, seconds = fit(
        learner, epochs=epochs, batch_size=batch_size, progress=progress, resume=resume,
        checkpoint_every=checkpoint_every, save_state=save_state, curriculum=curriculum,
        precision=precision, desc=f"train x{n_seeds} seeds")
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
                                  "torch_rng": torch.get_rng_state(), **cuda_rng_state(),
                                  "history": [dict(r) for r in histories[i]],
                                  "epoch": int(epochs), "seconds": float(seconds)}
            results.append(result)
    return results
