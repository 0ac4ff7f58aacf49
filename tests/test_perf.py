"""rce-bench perf runs and writes its report (the numbers themselves are a benchmark, not a test)."""
from __future__ import annotations

import io
import json

import pytest
import torch

from bench.tools import perf
from bench.hardware import fast_bf16


def test_bad_options_say_what_is_valid():
    for args, expected in ((["bogus=1"], "unknown option 'bogus=1'"),
                           (["parts=train,fly"], "unknown parts 'fly'"),
                           (["env=mars"], "valid: planar, pendulum, cartpole, arm"),
                           (["threads=-1"], "invalid threads"), (["seconds=0"], "invalid seconds"),
                           (["train=fast"], "unknown train 'fast'; valid: paper, quick")):
        with pytest.raises(perf.PerfError, match=expected):
            perf.parse(args)


def test_report_has_every_measured_part(tmp_path):
    previous = torch.get_num_threads()
    try:
        opts = perf.parse(["parts=peak,train,parallel,data", "env=planar", "seconds=0.01",
                           "threads=1", "batch=16", "seeds=2", f"out={tmp_path}"])
        out = io.StringIO()
        report = perf.run(opts, out)
    finally:
        torch.set_num_threads(previous)
    written = json.loads(next(tmp_path.glob("*.json")).read_text())
    precisions = ["fp32", "bf16"] if fast_bf16(torch.device("cpu"))[0] else ["fp32"]
    assert sorted(written["peak"]) == sorted(precisions)
    for precision in precisions:
        assert written["peak"][precision]["gflops"] == pytest.approx(
            report["peak"][precision]["gflops"]) and written["peak"][precision]["gflops"] > 0
    trains = {(r["model"], r["batch"], r["precision"]): r for r in written["train"]}
    # batch=16, and the paper and quick profiles' batch sizes, per model and precision
    batches = {16} | {int(perf._cfg(["env=planar", f"profile={name}"]).profile.batch_size)
                      for name in ("paper", "quick")}
    assert set(trains) == {(m, b, p) for m in ("rce", "e2c") for b in batches for p in precisions}
    for (_, _, precision), r in trains.items():
        # FLOPs counted from the layer shapes: the planar MLPs do > 2 x 1600 x 300 per sample
        assert r["mflop_per_sample"] > 2 * 2 * 1600 * 300 / 1e6 and r["samples_per_s"] > 0
        assert r["fraction_of_peak"] == pytest.approx(
            r["gflops"] / written["peak"][precision]["gflops"])
        assert r["page_faults_per_step"] >= 0 and isinstance(r["huge_pages"], bool)
    verdicts = {t["target"]: t["verdict"] for t in written["targets"]}
    assert len(verdicts) == len(perf.TARGETS)
    assert verdicts["planar iLQR episode (quick) <= 0.5 s"] == "not measured"   # no plan part
    if "bf16" in precisions:
        assert verdicts["MLP-domain training >= 25% of the bf16 peak at batch 32"] in ("met", "missed")
    assert {r["model"] for r in written["parallel"]} == {"rce", "e2c"}
    assert all(r["speedup"] > 0 and r["seeds"] == 2 for r in written["parallel"])
    (data,) = written["data"]
    assert data["frames"] == 2 * 1000   # planar: one frame per observation, x_t and x_{t+1}
    assert "matmul peak" in out.getvalue() and "frames/s" in out.getvalue()


def test_planning_timing_runs_the_runners_planner():
    r = perf.bench_plan("planar", "oracle", "smoke", 2, torch.device("cpu"))
    assert r["episodes"] == 2 and r["T"] == 8 and r["seconds"] > 0 and 0.0 <= r["success"] <= 1.0


def test_compile_part_times_compiled_against_eager_steps():
    assert "compile" in perf.PARTS and "compile" not in perf.parse([])["parts"]   # opt-in
    previous = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        r = perf.bench_compile("planar", "rce", 8, torch.device("cpu"), 0.01, "fp32")
    finally:
        torch.set_num_threads(previous)
    assert r["pairs"] >= 10 and r["eager_ms"] > 0 and r["compiled_ms"] > 0 and r["speedup"] > 0
    assert r["compile_seconds"] > 0     # the first compiled steps compile: they cost more


def test_a_conv_domain_quick_run_is_estimated_from_its_quick_architecture():
    """The cart-pole target adds training at the quick architecture (the slower model in its
    faster precision) x the quick profile's samples and epochs, data and one planning episode;
    the paper architecture's rows do not count."""
    quick = perf._cfg(["env=cartpole", "profile=quick"])
    n, epochs, batch = int(quick.env.n_train), int(quick.profile.epochs), int(quick.profile.batch_size)
    row = lambda model, sps, profile="quick", precision="fp32": {   # noqa: E731
        "env": "cartpole", "model": model, "batch": batch, "precision": precision,
        "profile": profile, "image": "40px", "samples_per_s": sps, "fraction_of_peak": 0.5}
    report = {"threads": 1, "train": [row("rce", 300.0), row("e2c", 200.0), row("e2c", 150.0, precision="bf16"),
                                      row("rce", 5.0, "paper"), row("e2c", 4.0, "paper")],
              "data": [{"env": "cartpole", "seconds_per_1000": 10.0}],
              "plan": [{"env": "cartpole", "model": "rce", "profile": "quick", "episodes": 1, "seconds": 30.0}]}
    (target,) = [t for t in perf.targets(report) if t["target"].startswith("cartpole quick")]
    seconds = n * epochs / 200.0 + 10.0 * (n + int(quick.env.n_test)) / 1000 + 30.0
    assert target["value"].startswith(f"about {seconds / 60:.0f} min on 1 thread(s): training")
    assert target["verdict"] == ("met" if seconds <= 20 * 60 else "missed")
    report["train"] = [r for r in report["train"] if r["profile"] == "paper"]
    (target,) = [t for t in perf.targets(report) if t["target"].startswith("cartpole quick")]
    assert target["verdict"] == "not measured"
