"""Parallel seeds (bench/learn/parallel.py): each seed of a vmapped group is the sequential run of it,
up to the reparameterization noise, which is independent per seed."""
from __future__ import annotations

import json

import pytest
import torch
from omegaconf import OmegaConf

from baselines.e2c import E2C
from bench.domains.data import Dataset
from bench.learn.parallel import train_parallel
from bench.learn.train import BlurCurriculum, TrainingDiverged, TrainResult, train
from rce.model import RCE

NET = OmegaConf.create({"kind": "mlp", "encoder_hidden": [16, 16], "decoder_hidden": [16, 16]})
TRANSITION = OmegaConf.create({"l1": 8, "l2": 4, "l3": 8, "l5": 8, "l6": 8})
SHAPE = (1, 6, 6)
DEVICE = torch.device("cpu")
KW = dict(epochs=2, batch_size=16, lr=3e-3, weight_decay=1e-3, device=DEVICE, progress=False)


@pytest.fixture(autouse=True)
def one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def dataset(seed: int, n: int = 40) -> Dataset:
    g = torch.Generator().manual_seed(seed)
    x = (torch.rand(n, *SHAPE, generator=g) * 255).to(torch.uint8)
    x_next = (torch.rand(n, *SHAPE, generator=g) * 255).to(torch.uint8)
    s = torch.zeros(n, 2, dtype=torch.float64)
    return Dataset(x=x, u=torch.randn(n, 2, generator=g), x_next=x_next, s=s, s_next=s)


def model(cls, seed: int):
    torch.manual_seed(seed)   # as bench.runs.runner builds a run's model
    return cls(obs_shape=SHAPE, n_u=2, n_z=2, net=NET, transition=TRANSITION)


def generators(seeds):
    return [torch.Generator().manual_seed(s) for s in seeds]


@pytest.fixture
def no_noise(monkeypatch):
    """The reparameterization noise switched off: training is then deterministic."""
    monkeypatch.setattr(torch, "randn_like", lambda t, **kw: torch.zeros_like(t))


@pytest.mark.parametrize("curriculum", [BlurCurriculum(), BlurCurriculum(sigma=1.0, epochs=2)],
                         ids=["sharp", "blur"])
@pytest.mark.parametrize("cls", [RCE, E2C])
def test_without_noise_each_seed_is_its_sequential_run(cls, curriculum, no_noise):
    seeds = [0, 1, 2]
    sequential = []
    for s in seeds:
        m = model(cls, s)
        result = train(m, dataset(s), generator=torch.Generator().manual_seed(s),
                       curriculum=curriculum, **KW)
        sequential.append((m, result))
    models = [model(cls, s) for s in seeds]
    results = train_parallel(models, [dataset(s) for s in seeds], generators(seeds),
                             curriculum=curriculum, **KW)
    for (m_seq, r_seq), m_par, r_par in zip(sequential, models, results):
        assert isinstance(r_par, TrainResult)
        for (name, p_seq), p_par in zip(m_seq.named_parameters(), m_par.parameters()):
            torch.testing.assert_close(p_par, p_seq, rtol=1e-4, atol=1e-5, msg=name)
        assert [row["loss"] for row in r_par.history] == pytest.approx(
            [row["loss"] for row in r_seq.history], rel=1e-5)
        # the final state is a sequential run's kind: its optimizer state loads into a new Adam
        opt = torch.optim.Adam(m_par.parameters())
        opt.load_state_dict(r_par.final_state["optimizer"])
        step = r_seq.final_state["optimizer"]["state"][0]["step"]
        assert r_par.final_state["optimizer"]["state"][0]["step"] == step
        torch.testing.assert_close(r_par.final_state["optimizer"]["state"][0]["exp_avg"],
                                   r_seq.final_state["optimizer"]["state"][0]["exp_avg"],
                                   rtol=1e-3, atol=1e-6)


def test_copies_of_one_seed_differ_only_by_independent_noise(monkeypatch):
    """Three copies of the same model, data and order: with the noise they train apart (the
    noise is drawn per seed), without it they stay identical."""
    copies = [0, 0, 0]
    models = [model(RCE, s) for s in copies]
    train_parallel(models, [dataset(0)] * 3, generators(copies), **KW)
    first = torch.cat([p.flatten() for p in models[0].parameters()])
    second = torch.cat([p.flatten() for p in models[1].parameters()])
    assert not torch.allclose(first, second)
    monkeypatch.setattr(torch, "randn_like", lambda t, **kw: torch.zeros_like(t))
    models = [model(RCE, s) for s in copies]
    train_parallel(models, [dataset(0)] * 3, generators(copies), **KW)
    for m in models[1:]:
        for p0, p in zip(models[0].parameters(), m.parameters()):
            torch.testing.assert_close(p, p0)


def test_a_diverging_seed_fails_alone():
    data = [dataset(s) for s in (0, 1, 2)]
    bad = data[1]
    data[1] = Dataset(x=bad.x.float() / 255, u=bad.u.clone(), x_next=bad.x_next.float() / 255,
                      s=bad.s, s_next=bad.s_next)
    data[1].u[:] = float("nan")
    for i in (0, 2):   # same dtype for stacking
        data[i] = Dataset(x=data[i].x.float() / 255, u=data[i].u, x_next=data[i].x_next.float() / 255,
                          s=data[i].s, s_next=data[i].s_next)
    results = train_parallel([model(RCE, s) for s in (0, 1, 2)], data, generators([0, 1, 2]), **KW)
    assert isinstance(results[1], TrainingDiverged) and results[1].epoch == 0
    for i in (0, 2):
        assert isinstance(results[i], TrainResult) and len(results[i].history) == 2
        assert all(torch.isfinite(torch.tensor(row["loss"])) for row in results[i].history)


def test_a_killed_group_resumes_where_it_stopped():
    seeds = [3, 4]
    saved: list[dict] = []
    kw = {**KW, "epochs": 3}
    full = [model(RCE, s) for s in seeds]
    torch.manual_seed(123)
    train_parallel(full, [dataset(s) for s in seeds], generators(seeds), checkpoint_every=1,
                   save_state=saved.append, **kw)
    resumed = [model(RCE, s) for s in seeds]
    state = saved[0]                                   # after epoch 1 of 3
    assert state["epoch"] == 1
    results = train_parallel(resumed, [dataset(s) for s in seeds], generators(seeds),
                             resume=state, **kw)
    for m_full, m_res in zip(full, resumed):
        for p, q in zip(m_full.parameters(), m_res.parameters()):
            assert torch.equal(p, q)
    assert [row["epoch"] for row in results[0].history] == [0, 1, 2]


def test_run_with_parallel_seeds_writes_each_seed(tmp_path):
    from tests.test_cli import rce_bench

    out = rce_bench("run", "model=rce", "profile=smoke", "seed=5", "train.parallel_seeds=2",
                    f"results_dir={tmp_path}", "progress=false")
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("rce planar")]
    assert [ln.split()[3] for ln in lines] == ["seed=5", "seed=6"]
    for seed in (5, 6):
        run = tmp_path / "runs" / "smoke" / "planar" / "rce" / "noise=0" / f"seed={seed}"
        metrics = json.loads((run / "metrics.json").read_text())
        assert metrics["status"] == "ok" and metrics["parallel_seeds"] == 2
        assert metrics["recon_loss"] > 0 and (run / "checkpoint.pt").exists()
        assert not list(run.parent.glob("*group_checkpoint*"))   # removed once the group is written
    bad = rce_bench("run", "train.parallel_seeds=0", f"results_dir={tmp_path}")
    assert bad.returncode == 2 and "train.parallel_seeds" in bad.stderr


def test_a_parallel_group_whose_training_diverges_records_each_seed_as_failed(tmp_path):
    from tests.test_cli import rce_bench

    out = rce_bench("run", "model=e2c", "profile=smoke", "profile.lr=1e8", "profile.epochs=5",
                    "train.parallel_seeds=2", f"results_dir={tmp_path}", "progress=false")
    assert out.returncode == 1
    for seed in (0, 1):
        run = tmp_path / "runs" / "smoke" / "planar" / "e2c" / "noise=0" / f"seed={seed}"
        metrics = json.loads((run / "metrics.json").read_text())
        assert metrics["status"] == "failed" and "not finite" in metrics["reason"]
        assert isinstance(metrics["failed_epoch"], int) and metrics["plan_loss"] is None
