"""What a run does when something goes wrong that is not bad input: an optional file that
cannot be written, an internal error, and a long training without a terminal."""
import json
import re

import pytest

import bench.runs.recording as recording
import bench.runs.runner as runner
from bench.cli import compose, main
from bench.experiments.sweep import run_plan_line
from bench.learn.train import TrainProgress

SMOKE = ["env=planar", "profile=smoke", "progress=false", "threads=1"]


def run_folder(root, model):
    return root / "runs" / "smoke" / "planar" / model / "noise=0" / "seed=0"


def test_a_recorder_that_fails_loses_nothing_and_says_how_to_redo_it(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("disk quota exceeded")

    monkeypatch.setattr(recording, "write_recording", broken)
    assert main(["run", "model=rce", *SMOKE, f"results_dir={tmp_path}"]) == 0
    run = run_folder(tmp_path, "rce")
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["recon_loss"] > 0 and metrics["plan_loss"] > 0
    assert metrics["artifacts_failed"] == {"recording.rrd": "RuntimeError: disk quota exceeded"}
    assert metrics["files"] == {"latent_map": "latent_map.png"}
    assert (run / "checkpoint.pt").is_file() and (run / "latent_map.png").is_file()
    assert not (run / "recording.rrd").exists()
    warnings = [ln for ln in capsys.readouterr().err.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and f"rce-bench record {run}" in warnings[0]
    assert "disk quota exceeded" in warnings[0]
    # the redo the warning names: the recording is made and the run no longer lists a failure
    monkeypatch.undo()
    assert main(["record", str(run)]) == 0
    metrics = json.loads((run / "metrics.json").read_text())
    assert "artifacts_failed" not in metrics and (run / "recording.rrd").is_file()
    assert metrics["files"] == {"recording": "recording.rrd", "latent_map": "latent_map.png"}


def test_an_internal_error_is_one_paragraph_and_its_traceback_is_in_the_run_folder(
        tmp_path, monkeypatch, capsys):
    def broken(run):
        raise RuntimeError("boom in the planner")

    monkeypatch.setattr(runner, "_plan_run", broken)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.delenv("RCE_BENCH_DEBUG", raising=False)
    args = ["run", "model=oracle", *SMOKE, f"results_dir={tmp_path}"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if "internal error" in ln]
    assert len(lines) == 1
    assert "in stage 'plan'" in lines[0] and "RuntimeError: boom in the planner" in lines[0]
    assert "HYDRA_FULL_ERROR=1" in lines[0]
    saved = run_folder(tmp_path, "oracle").with_name("seed=0.partial") / "error.log"
    assert str(saved) in lines[0]
    text = saved.read_text()
    assert "Traceback (most recent call last)" in text and "boom in the planner" in text
    assert not (run_folder(tmp_path, "oracle") / "metrics.json").exists()
    # the documented switch shows the traceback itself
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(RuntimeError, match="boom in the planner"):
        main(args)


def test_training_without_a_terminal_logs_epoch_loss_elapsed_and_eta(tmp_path, monkeypatch,
                                                                     capsys):
    monkeypatch.setattr(TrainProgress, "interval", 0.0)   # a line per batch instead of per minute
    assert main(["run", "model=e2c", *SMOKE, f"results_dir={tmp_path}"]) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("train: ")]
    pattern = re.compile(r"^train: epoch (\d+)/2 batch (\d+)/(\d+) loss (-?\d+\.\d+) "
                         r"elapsed \d+s ETA (\d+s|\?)$")
    assert lines and all(pattern.match(ln) for ln in lines), lines[:3]
    first = pattern.match(lines[0])
    assert first.group(1) == "1" and first.group(2) == "1" and first.group(5) != "?"


def test_the_eta_exists_after_the_first_batch(monkeypatch):
    clock = iter([100.0, 102.0])
    monkeypatch.setattr("bench.learn.train.time.perf_counter", lambda: next(clock))
    meter = TrainProgress("t", epochs=10, batches_per_epoch=5, progress=False)
    assert meter.eta(100.0) is None
    meter.done += 1
    assert meter.eta(102.0) == pytest.approx(49 * 2.0)   # 49 batches left at 2 s each
    resumed = TrainProgress("t", epochs=10, batches_per_epoch=5, first_epoch=4, progress=False)
    resumed.done += 2
    assert resumed.eta(resumed.start + 1.0) == pytest.approx(28 * 0.5)


def test_a_run_says_what_it_will_do_and_about_how_long_before_any_work(tmp_path, capsys):
    cfg = compose(["model=e2c", "env=cartpole", "noise=2", "profile=paper", "threads=2",
                   f"results_dir={tmp_path}"])
    line = run_plan_line(cfg)
    assert line.startswith("cartpole e2c noise=2 seed=0 profile=paper: 15000 samples, 500 epochs,")
    assert re.search(r"about \d+d\d+h on cpu \(2 threads\); profile=smoke for a check, "
                     r"device=cuda on a GPU$", line), line
    assert main(["run", "model=random", *SMOKE, f"results_dir={tmp_path}"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("planar random noise=0 seed=0 profile=smoke: ")
    assert "planning steps on the true system, about" in out[0]


def test_without_a_terminal_the_first_progress_line_comes_within_10_s(monkeypatch, caplog):
    """A line after the first 10 s (not after the first minute), then one a minute."""
    import logging

    now = [0.0]
    monkeypatch.setattr("bench.learn.train.time.perf_counter", lambda: now[0])
    meter = TrainProgress("train", epochs=100, batches_per_epoch=50, progress=False)
    with caplog.at_level(logging.INFO, logger="bench.learn.train"):
        for t in (3.0, 9.0, 10.5, 30.0, 69.0, 71.0):
            now[0] = t
            meter.batch(0, lambda: 1.0)
    times = [r.getMessage() for r in caplog.records if r.getMessage().startswith("train: ")]
    assert len(times) == 2                              # at 10.5 s, then at 71 s (60 s later)
    assert "batch 3/50" in times[0] and "elapsed 10s" in times[0] and "batch 6/50" in times[1]
