"""Runs that survive kills, corrupt checkpoints and diverging losses without losing results."""
import csv
import json
import os
import signal
import subprocess
import sys
import time

from tests.test_cli import rce_bench

SMALL = ["model=rce", "env=planar", "profile=smoke", "profile.n_train=1500", "profile.epochs=20",
         "checkpoint_every=1", "progress=false", "threads=1"]
RESULT_KEYS = ("recon_loss", "pred_loss", "latent_r2", "plan_loss", "success", "train_terms")


def _run_dir(root):
    return root / "runs" / "planar" / "rce" / "noise=0" / "seed=0"


def _log_without_time(path):
    with open(path) as f:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]


def test_killed_run_resumes_from_its_checkpoint_and_matches_an_uninterrupted_run(tmp_path):
    ref = rce_bench("run", *SMALL, f"results_dir={tmp_path / 'a'}")
    assert ref.returncode == 0, ref.stderr
    root = tmp_path / "b"
    stage = _run_dir(root).with_name("seed=0.partial")
    proc = subprocess.Popen([sys.executable, "-m", "bench.cli", "run", *SMALL, f"results_dir={root}"],
                            env={**os.environ, "MUJOCO_GL": "egl"}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while not (stage / "checkpoint.pt").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (_run_dir(root) / "metrics.json").exists(), "killed before the end: no finished run"
    again = rce_bench("run", *SMALL, f"results_dir={root}")
    assert again.returncode == 0, again.stderr
    assert "resuming training at epoch" in again.stderr
    a = json.loads((_run_dir(tmp_path / "a") / "metrics.json").read_text())
    b = json.loads((_run_dir(root) / "metrics.json").read_text())
    assert {k: a[k] for k in RESULT_KEYS} == {k: b[k] for k in RESULT_KEYS}  # bit-identical on CPU
    assert _log_without_time(_run_dir(tmp_path / "a") / "train_log.csv") == \
        _log_without_time(_run_dir(root) / "train_log.csv")
    assert not stage.exists()


def test_truncated_checkpoint_is_a_clear_error_or_a_fresh_start(tmp_path):
    stage = _run_dir(tmp_path).with_name("seed=0.partial")
    ok = rce_bench("run", *SMALL, "profile.epochs=2", f"results_dir={tmp_path}")
    assert ok.returncode == 0
    # fake a killed run: its stage folder with this config and a truncated checkpoint
    final = _run_dir(tmp_path)
    stage.mkdir()
    (stage / "config.yaml").write_bytes((final / "config.yaml").read_bytes())
    data = (final / "checkpoint.pt").read_bytes()
    (stage / "checkpoint.pt").write_bytes(data[: len(data) // 2])
    (final / "metrics.json").unlink()
    out = rce_bench("run", *SMALL, "profile.epochs=2", f"results_dir={tmp_path}")
    assert out.returncode == 2
    assert "checkpoint.pt" in out.stderr and "is unreadable" in out.stderr
    assert "bad_checkpoint=restart" in out.stderr and "Traceback" not in out.stderr
    fresh = rce_bench("run", *SMALL, "profile.epochs=2", "bad_checkpoint=restart", f"results_dir={tmp_path}")
    assert fresh.returncode == 0, fresh.stderr
    assert json.loads((final / "metrics.json").read_text())["status"] == "ok"


def test_diverging_loss_fails_the_run_with_its_reason(tmp_path):
    out = rce_bench("run", "model=e2c", "profile=smoke", "profile.lr=1e8", "profile.epochs=5",
                    "progress=false", f"results_dir={tmp_path}")
    assert out.returncode == 1
    run = tmp_path / "runs" / "planar" / "e2c" / "noise=0" / "seed=0"
    m = json.loads((run / "metrics.json").read_text())
    assert m["status"] == "failed" and "not finite" in m["reason"]
    assert isinstance(m["failed_epoch"], int) and m["plan_loss"] is None
    # a failed run is not "done": asking again redoes it rather than skipping it
    again = rce_bench("run", "model=e2c", "profile=smoke", "profile.lr=1e8", "profile.epochs=5",
                      "progress=false", f"results_dir={tmp_path}")
    assert "already done" not in again.stderr
