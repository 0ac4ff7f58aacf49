"""precision=fp32|bf16|auto (SPEC section 3): what runs in bf16, what stays fp32, how a run's
precision is chosen, checked and kept in its identity."""
import json

import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

import bench.hardware as hardware
from bench.cli import compose, main
from bench.domains.data import generate
from bench.domains import domain_of
from bench.hardware import HardwareError, resolve_precision
from bench.learn.models import build_model
from bench.learn.train import make_optimizer, mixed_precision, train_step

MATMULS = {"mm", "addmm", "bmm", "convolution", "linear", "matmul", "baddbmm"}


class OpDtypes(TorchDispatchMode):
    """Records (op name, dtypes of its tensor inputs) of every aten op run inside the mode."""

    def __init__(self):
        super().__init__()
        self.ops = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        dtypes = [a.dtype for a in args if isinstance(a, torch.Tensor)]
        self.ops.append((func.overloadpacket.__name__, dtypes))
        return func(*args, **(kwargs or {}))


def one_step(env, model_name, precision):
    cfg = compose([f"model={model_name}", f"env={env}", "profile=smoke"])
    domain = domain_of(cfg, 0.0)
    torch.manual_seed(0)
    model = build_model(cfg, domain, torch.device("cpu"))
    data = generate(domain, 16, 0)
    batch = {"x": torch.as_tensor(data["x"], dtype=torch.float32) / 255, "u": torch.as_tensor(data["u"]),
             "x_next": torch.as_tensor(data["x_next"], dtype=torch.float32) / 255}
    opt = make_optimizer(model.parameters(), lr=1e-3, weight_decay=0.0, device=torch.device("cpu"))
    forward = OpDtypes()

    def recorded_loss(b):
        with forward:
            return model.loss(b)

    with mixed_precision(model, precision), OpDtypes() as record:
        loss, terms = train_step(recorded_loss, opt, batch)
    return model, opt, loss, terms, record.ops, forward.ops


@pytest.mark.parametrize("env, model_name", [("planar", "rce"), ("planar", "e2c"),
                                             ("cartpole", "rce")])
def test_bf16_runs_the_network_matmuls_in_bf16_and_keeps_the_loss_in_fp32(env, model_name):
    model, opt, loss, terms, ops, forward = one_step(env, model_name, "bf16")
    # the networks' layers (nn.Linear -> addmm, nn.Conv2d -> convolution) all ran in bf16 ...
    layers = [dtypes for name, dtypes in forward if name in ("addmm", "convolution")]
    assert layers and all(set(d) == {torch.bfloat16} for d in layers)
    assert sum(torch.bfloat16 in d for name, d in ops if name in MATMULS) > len(layers)  # + bwd
    # ... and the loss's own small products (B u, A z, M v: batched matmuls) in fp32
    products = [dtypes for name, dtypes in forward if name == "bmm"]
    assert products and all(set(d) == {torch.float32} for d in products)
    assert loss.dtype == torch.float32 and all(t.dtype == torch.float32 for t in terms.values())
    # the loss: every reduction, exp and log of its forward pass ran on fp32 inputs (in the
    # backward pass the layers' own bias-gradient sums are bf16, as autocast makes them)
    assert all(torch.bfloat16 not in d for name, d in forward
               if name in ("sum", "mean", "exp", "log", "log1p", "tanh", "softplus",
                           "binary_cross_entropy_with_logits"))
    assert all(p.dtype == torch.float32 for p in model.parameters())
    for state in opt.state.values():
        assert state["exp_avg"].dtype == state["exp_avg_sq"].dtype == torch.float32
    assert model.autocast_dtype is None                      # evaluation and planning: fp32
    if env == "cartpole":
        conv = [p for p in model.parameters() if p.ndim == 4]
        assert conv and all(p.is_contiguous(memory_format=torch.channels_last) for p in conv)


def test_fp32_runs_nothing_in_bf16():
    *_, ops, _ = one_step("planar", "rce", "fp32")
    assert all(torch.bfloat16 not in dtypes for _, dtypes in ops)


def test_bf16_loss_is_close_to_fp32_loss():
    losses = [float(one_step("planar", "rce", p)[2].detach()) for p in ("fp32", "bf16")]
    assert losses[1] == pytest.approx(losses[0], rel=2e-2)
    assert losses[1] != losses[0]                            # it did run in another precision


def test_auto_picks_bf16_where_the_cpu_has_bf16_units(monkeypatch):
    cpu = torch.device("cpu")
    monkeypatch.setattr(hardware, "cpu_flags", lambda *_: {"avx2", "amx_bf16"})
    assert resolve_precision("auto", cpu) == ("bf16", "precision auto: bf16 on cpu (this CPU has amx_bf16)")
    assert resolve_precision("bf16", cpu) == ("bf16", "")
    monkeypatch.setattr(hardware, "cpu_flags", lambda *_: {"avx2"})
    chosen, note = resolve_precision("auto", cpu)
    assert chosen == "fp32" and "neither amx_bf16 nor avx512_bf16" in note
    with pytest.raises(HardwareError, match="invalid value for precision: 'bf16' on cpu"):
        resolve_precision("bf16", cpu)
    assert resolve_precision("fp32", cpu) == ("fp32", "")


def test_bf16_without_bf16_units_is_a_one_line_error_at_start(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(hardware, "cpu_flags", lambda *_: set())
    assert main(["run", "model=rce", "profile=smoke", "precision=bf16", f"results_dir={tmp_path}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "precision: 'bf16'" in err[0] and "valid here: fp32 or auto" in err[0]
    assert not (tmp_path / "runs").exists()


def test_the_precision_is_recorded_and_part_of_the_runs_identity(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(hardware, "cpu_flags", lambda *_: {"amx_bf16"})
    common = ["run", "model=rce", "profile=smoke", "progress=false", "threads=1",
              f"results_dir={tmp_path}"]
    assert main([*common, "precision=auto"]) == 0
    assert "precision auto: bf16 on cpu" in capsys.readouterr().err
    run = tmp_path / "runs" / "smoke" / "planar" / "rce" / "noise=0" / "seed=0"
    assert json.loads((run / "metrics.json").read_text())["precision"] == "bf16"
    assert main([*common, "precision=bf16"]) == 0                 # the same run: reused
    assert "already done" in capsys.readouterr().err
    assert main([*common, "precision=fp32"]) == 2                 # never reused as fp32
    assert "precision 'bf16' -> 'fp32'" in capsys.readouterr().err   # what differs, stored first


def test_parallel_seeds_train_in_the_precision_auto_resolved(tmp_path, monkeypatch, capsys):
    """A group of seeds trained in one process gets the run's resolved precision, not 'auto'."""
    monkeypatch.setattr(hardware, "cpu_flags", lambda *_: {"amx_bf16"})
    logs = {}
    for precision in ("auto", "fp32"):
        root = tmp_path / precision
        assert main(["run", "model=rce", "profile=smoke", "progress=false", "threads=1",
                     "train.parallel_seeds=2", f"precision={precision}", f"results_dir={root}"]) == 0
        run = root / "runs" / "smoke" / "planar" / "rce" / "noise=0" / "seed=1"
        assert json.loads((run / "metrics.json").read_text())["precision"] == (
            "bf16" if precision == "auto" else "fp32")
        logs[precision] = (run / "train_log.csv").read_text().splitlines()[1].split(",")[1]
    assert logs["auto"] != logs["fp32"]          # the bf16 group's first epoch loss differs


def test_device_is_checked_where_the_run_executes_not_where_a_sweep_is_submitted(tmp_path, capsys):
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    args = ["experiment=table1", "profile=smoke", "device=cuda", f"results_dir={tmp_path}"]
    assert main(["sweep", "--dry-run", *args]) == 0
    assert "table1 (planar, profile smoke)" in capsys.readouterr().out
    # the job that lands on a machine without the device: a failed run with the reason
    from bench.runs.runner import execute

    cfg = compose(["model=rce", "profile=smoke", "device=cuda", f"results_dir={tmp_path}"])
    metrics = execute(cfg)
    assert metrics["status"] == "failed" and "no CUDA GPU is visible" in metrics["reason"]
    saved = tmp_path / "runs" / "smoke" / "planar" / "rce" / "noise=0" / "seed=0" / "metrics.json"
    assert json.loads(saved.read_text())["status"] == "failed"
    # the local run keeps its early check
    assert main(["run", "model=rce", "profile=smoke", "device=cuda",
                 f"results_dir={tmp_path / 'other'}"]) == 2


def test_a_run_flushes_denormals_to_zero_and_records_it(tmp_path):
    """Denormal weights (PCC's weight decay makes them) slow an Intel CPU's matmuls ~10x;
    a run reads and writes them as zero (bench.hardware.flush_denormals) and says so."""
    supported = torch.set_flush_denormal(False)
    if supported:                                    # below fp32's smallest normal, 1.2e-38
        assert float(torch.tensor([1e-40]) * 1.0) != 0.0
    try:
        assert main(["run", "model=e2c", "profile=smoke", "profile.epochs=1", "progress=false",
                     "threads=1", "record=false", f"results_dir={tmp_path}"]) == 0
        run = tmp_path / "runs" / "smoke" / "planar" / "e2c" / "noise=0" / "seed=0"
        assert json.loads((run / "metrics.json").read_text())["versions"]["flush_denormal"] is supported
        if supported:                                # x86: the run's process now flushes
            assert float(torch.tensor([1e-40]) * 1.0) == 0.0
    finally:
        torch.set_flush_denormal(False)
