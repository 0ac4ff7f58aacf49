"""Tables from run directories: exact means, stds, counts and Welch p-values on synthetic runs."""
import csv
import json
import math
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from scipy.special import stdtr

from bench.tables import METRICS, TIDY_METRICS, TableSpec, build, collect

ROOT = Path(__file__).resolve().parents[1]
PAPER_CSV = ROOT.parent / "shared" / "paper_tables.csv"
ENVS = {1: "planar", 2: "pendulum", 3: "cartpole", 4: "arm"}

SPEC = TableSpec(
    name="table1", table=1, title="Planar System", env="planar", profile="quick", seeds=4,
    models=("rce", "e2c"), references=("oracle", "random"), noise=(0.0, 2.0),
    paper=({"model": "rce", "noise": 0, "recon": [3.6, 1.7], "pred": [6.2, 2.8],
            "plan": [21.4, 2.9], "success": 100},
           {"model": "e2c", "noise": 0, "recon": [7.4, 1.7], "pred": [9.3, 2.8],
            "plan": [26.3, 4.9], "success": 100}))

# (model, noise, seed) -> (recon, pred, plan, success); None: the model has no such metric
OK = {
    ("rce", 0, 0): (1.0, 2.0, 10.0, 1.0), ("rce", 0, 1): (2.0, 3.0, 12.0, 1.0),
    ("rce", 0, 2): (3.0, 5.0, 11.0, 0.0), ("rce", 0, 3): (4.0, 4.0, 15.0, 1.0),
    ("e2c", 0, 0): (5.0, 6.0, 20.0, 0.0), ("e2c", 0, 1): (7.0, 9.0, 25.0, 1.0),
    ("e2c", 0, 2): (9.0, 8.0, 21.0, 0.0),
    ("oracle", 0, 0): (None, None, 3.0, 1.0), ("oracle", 0, 1): (None, None, 4.0, 1.0),
    ("oracle", 0, 2): (None, None, 5.0, 1.0), ("oracle", 0, 3): (None, None, 6.0, 1.0),
    ("random", 0, 0): (None, None, 90.0, 0.0), ("random", 0, 1): (None, None, 80.0, 0.0),
    ("rce", 2, 0): (6.0, 7.0, 30.0, 1.0), ("rce", 2, 1): (8.0, 9.0, 34.0, 0.0),
    ("e2c", 2, 0): (9.0, 9.0, 40.0, 0.0),
}
FAILED = {("e2c", 0, 3), ("e2c", 2, 1)}


def write_run(root, model, noise, seed, values=(None,) * 4, status="ok", profile="quick",
              env="planar", folder=None):
    run = root / "runs" / env / model / f"noise={noise:g}" / (folder or f"seed={seed}")
    run.mkdir(parents=True)
    metrics = {"model": model, "env": env, "noise": float(noise), "seed": seed,
               "profile": profile, "status": status, "reason": None if status == "ok" else "diverged",
               **dict(zip(METRICS, values)), "latent_r2": None, "train_seconds": 1.5,
               "plan_seconds": 0.5, "data_seconds": 0.1}
    (run / "metrics.json").write_text(json.dumps(metrics))


@pytest.fixture()
def results(tmp_path):
    for (model, noise, seed), values in OK.items():
        write_run(tmp_path, model, noise, seed, values)
    for model, noise, seed in FAILED:   # a failed run's numbers must never be averaged in
        write_run(tmp_path, model, noise, seed, (999.0, 999.0, 999.0, 1.0), status="failed")
    # none of these belongs in the table
    write_run(tmp_path, "rce", 0, 0, (500.0,) * 4, folder="seed=5.partial")  # killed run
    write_run(tmp_path, "rce", 0, 4, (500.0,) * 4)                          # seed outside 0..3
    write_run(tmp_path, "rce", 1, 0, (500.0,) * 4)                          # noise not in table
    write_run(tmp_path, "rce", 0, 0, (500.0,) * 4, env="pendulum")          # another env
    write_run(tmp_path, "e2c", 2, 3, (500.0,) * 4, profile="smoke")         # another profile
    return tmp_path


def mean(v):
    return sum(v) / len(v)


def std(v):   # sample standard deviation (ddof 1)
    m = mean(v)
    return math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))


def welch(a, b):
    """Welch's t-test written out: t, Welch-Satterthwaite df, two-sided p from the t CDF."""
    va, vb = std(a) ** 2 / len(a), std(b) ** 2 / len(b)
    t = (mean(a) - mean(b)) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    return 2 * stdtr(df, -abs(t))


def column(model, noise, i, scale=1.0):
    return [v[i] * scale for (m, n, s), v in sorted(OK.items()) if m == model and n == noise]


def test_cells_are_exact_means_stds_counts_and_welch_p(results):
    built = build(SPEC, results)
    s = built.summary.set_index(["noise", "model"])
    assert list(built.summary["model"]) == ["rce", "e2c", "oracle", "random"] * 2
    expected_counts = {(0.0, "rce"): (4, 0, 0), (0.0, "e2c"): (3, 1, 0), (0.0, "oracle"): (4, 0, 0),
                       (0.0, "random"): (2, 0, 2), (2.0, "rce"): (2, 0, 2), (2.0, "e2c"): (1, 1, 2),
                       (2.0, "oracle"): (0, 0, 4), (2.0, "random"): (0, 0, 4)}
    for key, (ok, failed, missing) in expected_counts.items():
        got = tuple(s.loc[key, ["n_ok", "n_failed", "n_missing"]])
        assert got == (ok, failed, missing), key
    for i, metric in enumerate(METRICS):
        scale = 100.0 if metric == "success" else 1.0
        for model in ("rce", "e2c"):
            v = column(model, 0, i, scale)
            assert s.loc[(0.0, model), f"{metric}_mean"] == pytest.approx(mean(v), abs=1e-12)
            assert s.loc[(0.0, model), f"{metric}_std"] == pytest.approx(std(v), abs=1e-12)
        p = welch(column("rce", 0, i, scale), column("e2c", 0, i, scale))
        assert s.loc[(0.0, "rce"), f"{metric}_p"] == pytest.approx(p, rel=1e-9)
        assert s.loc[(0.0, "e2c"), f"{metric}_p"] == pytest.approx(p, rel=1e-9)
        assert math.isnan(s.loc[(0.0, "oracle"), f"{metric}_p"])
        assert math.isnan(s.loc[(2.0, "rce"), f"{metric}_p"])   # one E2C seed: no test
    # a few cells by hand: the failed E2C seed (999) is not in the mean
    assert s.loc[(0.0, "rce"), "recon_loss_mean"] == 2.5
    assert s.loc[(0.0, "e2c"), "recon_loss_mean"] == 7.0
    assert s.loc[(0.0, "rce"), "success_mean"] == 75.0
    assert s.loc[(0.0, "oracle"), "plan_loss_mean"] == 4.5
    assert s.loc[(0.0, "oracle"), "success_mean"] == 100.0
    assert math.isnan(s.loc[(0.0, "oracle"), "recon_loss_mean"])
    assert s.loc[(2.0, "e2c"), "plan_loss_mean"] == 40.0
    assert math.isnan(s.loc[(2.0, "e2c"), "plan_loss_std"])
    assert math.isnan(s.loc[(2.0, "oracle"), "plan_loss_mean"])
    # the paper's values beside ours
    e2c = s.loc[(0.0, "e2c")]
    assert (e2c["paper_plan_loss_mean"], e2c["paper_plan_loss_std"]) == (26.3, 4.9)
    assert s.loc[(0.0, "rce"), "paper_success_mean"] == 100
    assert math.isnan(s.loc[(2.0, "rce"), "paper_recon_loss_mean"])


def test_files_written_and_the_tidy_frame(results):
    built = build(SPEC, results)
    names = sorted(p.name for p in built.paths)
    assert names == ["runs.csv", "table1.csv", "table1.md", "table1.tex"]
    md = (results / "tables" / "table1.md").read_text()
    assert "| 0 | RCE | 4/4 | 2.50 ± 1.29 | 3.6 ± 1.7 |" in md
    assert "| 0 | E2C | 3/4 (1 failed) | 7.00 ± 2.00 | 7.4 ± 1.7 |" in md
    assert "| 2 | E2C | 1/4 (1 failed) | 9.00 |" in md
    assert "Welch p, RCE vs E2C" in md and "| 0 | random | 2/4 |" in md
    assert "16/32 runs finished, 2 failed, 14 missing" in md
    assert "16/32 runs finished, 2 failed, 14 missing" in built.summary_line()
    tex = (results / "tables" / "table1.tex").read_text()
    assert r"\begin{tabular}" in tex and r"\bottomrule" in tex and r"2.50 $\pm$ 1.29" in tex
    table_csv = list(csv.DictReader((results / "tables" / "table1.csv").open()))
    assert len(table_csv) == 8 and float(table_csv[0]["recon_loss_mean"]) == 2.5
    # tidy: one row per (model, env, noise, seed, metric) of every finished run, no *.partial
    tidy = collect(results)
    runs = len(OK) + len(FAILED) + 4
    assert len(tidy) == runs * len(TIDY_METRICS)
    assert not tidy.duplicated(["env", "model", "noise", "seed", "profile", "metric"]).any()
    assert 5 not in set(tidy["seed"])
    saved = list(csv.DictReader((results / "runs.csv").open()))
    assert len(saved) == len(tidy) and set(saved[0]) == set(tidy.columns)


@pytest.mark.parametrize("table", [1, 2, 3, 4])
def test_experiment_configs_carry_the_papers_grid_and_values(table):
    conf = OmegaConf.load(ROOT / "conf" / "experiment" / f"table{table}.yaml")
    exp = conf.experiment
    assert exp.name == f"table{table}" and exp.table == table
    assert exp.models == "rce,e2c" and exp.references == "oracle,random"
    assert {"override /env": ENVS[table]} in OmegaConf.to_container(conf.defaults)
    params = OmegaConf.to_container(conf.hydra.sweeper.params)   # unresolved: the grid's source
    assert params == {"model": "${experiment.models},${experiment.references}",
                      "noise": "${experiment.noise}", "seed": "range(${profile.seeds})"}
    if not PAPER_CSV.exists():
        pytest.skip(f"{PAPER_CSV} is not there")
    rows = [r for r in csv.DictReader(PAPER_CSV.open()) if int(r["table"]) == table]
    assert exp.noise == ",".join(dict.fromkeys(r["noise_std"] for r in rows))
    assert {r["domain"] for r in rows} == {ENVS[table]}
    paper = {(p["model"], float(p["noise"])): p for p in OmegaConf.to_container(exp.paper)}
    assert len(paper) == len(rows)
    for r in rows:
        p = paper[r["model"], float(r["noise_std"])]
        for key in ("recon", "pred", "plan"):
            assert p[key] == [float(r[f"{key}_mean"]), float(r[f"{key}_std"])]
        assert p["success"] == float(r["success_pct"])


def rce_bench(capsys, *args):
    """The CLI in this process (its table path loads no torch): (exit code, stdout, stderr)."""
    from bench.cli import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_table_command_picks_the_profile_there_is_and_says_what_is_missing(tmp_path, capsys):
    write_run(tmp_path, "rce", 0, 0, (1.0, 2.0, 3.0, 1.0), profile="smoke")
    write_run(tmp_path, "oracle", 5, 1, (None, None, 3.0, 1.0), profile="smoke")
    code, out, err = rce_bench(capsys, "table", "table1", f"results_dir={tmp_path}")
    assert code == 0, err
    assert "2/32 runs finished, 0 failed, 30 missing (profile smoke)" in out
    assert "sweep experiment=table1 profile=smoke" in out
    assert (tmp_path / "tables" / "table1.md").exists()
    write_run(tmp_path, "e2c", 0, 0, (1.0, 2.0, 3.0, 1.0), profile="quick")
    code, out, err = rce_bench(capsys, "table", "table1", f"results_dir={tmp_path}")
    assert code == 2 and "smoke (2 runs)" in err and "quick (1 run)" in err
    code, out, err = rce_bench(capsys, "table", "table1", "profile=quick", f"results_dir={tmp_path}")
    assert code == 0 and "1/80 runs finished" in out
    code, out, err = rce_bench(capsys, "table", "table9")
    assert code == 2 and "unknown table 'table9'; valid: table1, table2, table3, table4" in err
