"""`make gpu-check` on the CPU (DEVICE=cpu): the script a GPU session runs, shrunk to seconds."""
import json
import os
import subprocess

import pytest
import torch

from bench.hardware import fast_bf16
from bench.tools import gpu_check


def test_bad_options_say_what_is_valid():
    for args, needle in ((["device=tpu"], "valid: cuda, cpu"), (["smoke_envs=maze"], "unknown smoke_envs 'maze'"),
                         (["conv_epochs=0"], "valid: an integer >= 1"), (["n_train=x"], "valid: an integer"),
                         (["speed=1"], "unknown option 'speed=1'")):
        with pytest.raises(gpu_check.GpuCheckError, match=needle):
            gpu_check.parse(args)


def test_make_gpu_check_runs_on_the_cpu(tmp_path):
    # the smoke runs take the same path as the paper runs (gpu_check._run): none here, for time
    args = (f"smoke_envs= paper_envs=planar,cartpole planar_epochs=1 conv_epochs=1 n_train=32 "
            f"T=2 out={tmp_path}")
    out = subprocess.run(["make", "--no-print-directory", "gpu-check", "DEVICE=cpu", f"GPU_CHECK_ARGS={args}"],
                         capture_output=True, text=True, timeout=600,
                         env={**os.environ, "MUJOCO_GL": "egl"},
                         cwd=os.path.dirname(os.path.dirname(__file__)))
    assert out.returncode == 0, out.stdout + out.stderr
    # the peak is measured in bf16 where this CPU has bf16 units (AMX or AVX512-BF16), else fp32
    precision = "bf16" if fast_bf16(torch.device("cpu"))[0] else "fp32"
    assert "gpu-check: all runs ok" in out.stdout and f"{precision} matmul peak" in out.stdout
    report = json.loads((tmp_path / "gpu_check.json").read_text())
    assert report["smoke"] == []
    paper = {r["overrides"][0]: r for r in report["paper"]}
    assert set(paper) == {"env=planar", "env=cartpole"}
    cart = paper["env=cartpole"]
    assert cart["metrics"]["sizes"]["n_train"] == 32 and cart["paper_n_train"] == 15000
    t = cart["throughput"]
    assert t["samples_per_s"] == pytest.approx(32 / cart["metrics"]["train_seconds"])
    assert t["table"] == "table3" and t["table_runs"] == 2 * 3 * 20
    assert t["table_hours"] > 0 and 0 < t["fraction_of_peak"] < 1.5
    assert f"about {t['table_hours']:.1f} h on this device" in out.stdout
