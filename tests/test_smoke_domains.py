"""Smoke runs of RCE and E2C on the pendulum, cart-pole and arm through the real command
(cleanrl-style): data generation, the conv/MLP nets, training, evaluation and latent planning.

Runs use the smoke profile with a smaller data set (the arm's 128x128 convs dominate the time)
and no recording; RCE and E2C of one domain share a results folder, hence one cached dataset.
"""
import json
import math

import pytest

from tests.test_cli import rce_bench

DOMAINS = ("pendulum", "cartpole", "arm")
# record=false: the recording (tests/test_recording.py) would take 3/4 of each run's time
TINY = ("profile=smoke", "profile.n_train=64", "profile.n_test=32", "profile.batch_size=32",
        "record=false")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return {name: tmp_path_factory.mktemp(name) for name in DOMAINS}


@pytest.mark.parametrize("name", DOMAINS)
@pytest.mark.parametrize("model", ["rce", "e2c"])
def test_smoke_run_on_each_domain(results, name, model):
    out = rce_bench("run", f"model={model}", f"env={name}", "noise=1", "seed=1", *TINY,
                    "progress=false", f"results_dir={results[name]}")
    assert out.returncode == 0, out.stderr[-3000:]
    run = results[name] / "runs" / "smoke" / name / model / "noise=1" / "seed=1"
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["env"] == name and metrics["model"] == model
    for key in ("recon_loss", "pred_loss", "plan_loss", "latent_r2"):
        assert metrics[key] is not None and math.isfinite(metrics[key]), key
    assert metrics["recon_loss"] > 0 and metrics["plan_loss"] > 0
    assert metrics["success"] in (0.0, 1.0)
    assert metrics["sizes"]["T"] == 8 and (run / "checkpoint.pt").exists()
