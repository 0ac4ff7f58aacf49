"""The paper's tables from the run directories: every run -> one tidy frame -> table{N}.{md,csv,tex}.

The tidy frame (results/runs.csv) has one row per (env, model, noise, seed, metric) with the run's
profile and status. A table is a view of it: the runs of one env and profile, rows noise x model
as in the paper, cells mean ± std over the seeds that finished with status ok (failed seeds are
counted beside, never averaged in), success as a percentage, the number of finished seeds, the
paper's value beside each cell, the oracle and random reference rows, and a Welch t-test p-value
for RCE vs E2C per noise level and metric.
"""
from __future__ import annotations

import json
import logging
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bench.config import noise_label
from bench.io import atomic_write_text

log = logging.getLogger(__name__)

METRICS = ("recon_loss", "pred_loss", "plan_loss", "success")
TIDY_METRICS = METRICS + ("reached", "final_goal_error", "latent_r2",
                          "train_seconds", "plan_seconds", "data_seconds")
TIDY_COLUMNS = ["env", "model", "noise", "seed", "profile", "status", "metric", "value"]
TITLES = {"recon_loss": "Reconstruction loss", "pred_loss": "Prediction loss",
          "plan_loss": "Planning loss", "success": "Success rate"}
PAPER_KEYS = {"recon_loss": "recon", "pred_loss": "pred", "plan_loss": "plan", "success": "success"}
MODEL_LABELS = {"rce": "RCE", "e2c": "E2C", "oracle": "oracle", "random": "random"}
DASH = "—"


# --- runs -> tidy frame --------------------------------------------------------------------------

def run_dirs(results_dir: str | Path) -> list[Path]:
    """Finished run directories (holding a metrics.json); `*.partial` folders are never results."""
    root = Path(results_dir) / "runs"
    return [p.parent for p in sorted(root.glob("*/*/noise=*/seed=*/metrics.json"))
            if not any(part.endswith(".partial") for part in p.relative_to(root).parts)]


def collect(results_dir: str | Path) -> pd.DataFrame:
    """Every finished run under results_dir as a tidy frame (TIDY_COLUMNS; value NaN where the
    run has no such metric, e.g. recon_loss of oracle, or any metric of a failed run)."""
    rows = []
    for run in run_dirs(results_dir):
        try:
            m = json.loads((run / "metrics.json").read_text())
        except (OSError, ValueError) as err:
            log.warning("skipping %s: unreadable metrics.json (%s)", run, err)
            continue
        for metric in TIDY_METRICS:
            value = m.get(metric)
            rows.append({"env": m["env"], "model": m["model"], "noise": float(m["noise"]),
                         "seed": int(m["seed"]), "profile": m.get("profile"),
                         "status": m.get("status"), "metric": metric,
                         "value": math.nan if value is None else float(value)})
    return pd.DataFrame(rows, columns=TIDY_COLUMNS)


def save_tidy(frame: pd.DataFrame, results_dir: str | Path) -> Path:
    path = Path(results_dir) / "runs.csv"
    atomic_write_text(path, frame.to_csv(index=False))
    return path


# --- the table's spec ----------------------------------------------------------------------------

@dataclass(frozen=True)
class TableSpec:
    """What a table shows: from the experiment's config (conf/experiment/<name>.yaml)."""
    name: str
    table: int
    title: str
    env: str
    profile: str
    seeds: int
    models: tuple[str, ...]        # the compared models; the p-value compares the first two
    references: tuple[str, ...]
    noise: tuple[float, ...]
    paper: tuple[dict, ...] = ()

    @classmethod
    def from_config(cls, cfg) -> "TableSpec":
        e = cfg.experiment
        if not e.name:
            raise ValueError("the config names no experiment (experiment=table1 ...)")
        split = lambda text: tuple(x.strip() for x in str(text).split(",") if x.strip())
        from omegaconf import OmegaConf

        return cls(name=e.name, table=int(e.table), title=e.title, env=cfg.env.name,
                   profile=cfg.profile.name, seeds=int(cfg.profile.seeds),
                   models=split(e.models), references=split(e.references),
                   noise=tuple(float(x) for x in split(e.noise)),
                   paper=tuple(OmegaConf.to_container(e.paper, resolve=True)))

    @property
    def all_models(self) -> tuple[str, ...]:
        return self.models + self.references

    @property
    def expected_runs(self) -> int:
        return len(self.all_models) * len(self.noise) * self.seeds

    def paper_value(self, model: str, noise: float, metric: str) -> tuple[float, float]:
        """(mean, std) of the paper's cell; success: (percent, NaN); NaN where the paper has none."""
        for row in self.paper:
            if row["model"] == model and noise_label(row["noise"]) == noise_label(noise):
                value = row.get(PAPER_KEYS[metric])
                if isinstance(value, (list, tuple)):
                    return float(value[0]), float(value[1])
                if value is not None:
                    return float(value), math.nan
        return math.nan, math.nan


def select(frame: pd.DataFrame, spec: TableSpec) -> pd.DataFrame:
    """The tidy rows of the table's grid: its env, profile, models, noise levels and seeds."""
    labels = {noise_label(n) for n in spec.noise}
    keep = ((frame["env"] == spec.env) & (frame["profile"] == spec.profile)
            & frame["model"].isin(spec.all_models) & frame["seed"].between(0, spec.seeds - 1)
            & frame["noise"].map(noise_label).isin(labels))
    return frame[keep]


def profiles_found(spec: TableSpec, results_dir: str | Path) -> dict[str, int]:
    """Finished runs of the table's env, models and noise levels per profile (any seed)."""
    frame = collect(results_dir)
    frame = frame[(frame["env"] == spec.env) & frame["model"].isin(spec.all_models)
                  & frame["noise"].map(noise_label).isin({noise_label(n) for n in spec.noise})]
    runs = frame.drop_duplicates(["model", "noise", "seed", "profile"])
    return {str(k): int(v) for k, v in runs["profile"].value_counts().sort_index().items()}


# --- statistics ----------------------------------------------------------------------------------

def welch_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided p-value of Welch's t-test (unequal variances); NaN with < 2 values on a side
    or no variance at all."""
    from scipy.stats import ttest_ind

    a, b = np.asarray(a, float), np.asarray(b, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if len(a) < 2 or len(b) < 2:
        return math.nan
    with warnings.catch_warnings():   # identical constant samples: scipy warns and returns NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(ttest_ind(a, b, equal_var=False).pvalue)


def summarise(frame: pd.DataFrame, spec: TableSpec) -> pd.DataFrame:
    """One row per (noise, model) in the paper's order: seed counts, mean and std (ddof 1) of
    each metric over the seeds with status ok (success in %), the paper's values, and the Welch
    p-value of models[0] vs models[1] on both compared rows."""
    rows = select(frame, spec)
    out = []
    for noise in spec.noise:
        at_noise = rows[rows["noise"].map(noise_label) == noise_label(noise)]
        values = {}
        for model in spec.all_models:
            runs = at_noise[at_noise["model"] == model]
            status = runs.drop_duplicates("seed").set_index("seed")["status"]
            ok = runs[runs["status"] == "ok"]
            n_ok, n_failed = int((status == "ok").sum()), int((status != "ok").sum())
            row = {"table": spec.table, "env": spec.env, "profile": spec.profile, "noise": noise,
                   "model": model, "role": "compared" if model in spec.models else "reference",
                   "seeds": spec.seeds, "n_ok": n_ok, "n_failed": n_failed,
                   "n_missing": spec.seeds - n_ok - n_failed}
            for metric in METRICS:
                v = ok[ok["metric"] == metric].sort_values("seed")["value"].to_numpy(float)
                v = v[np.isfinite(v)] * (100.0 if metric == "success" else 1.0)
                values[model, metric] = v
                row[f"{metric}_mean"] = float(v.mean()) if len(v) else math.nan
                row[f"{metric}_std"] = float(v.std(ddof=1)) if len(v) > 1 else math.nan
                paper_mean, paper_std = spec.paper_value(model, noise, metric)
                row[f"paper_{metric}_mean"], row[f"paper_{metric}_std"] = paper_mean, paper_std
            out.append(row)
        if len(spec.models) >= 2:
            first, second = spec.models[:2]
            for metric in METRICS:
                p = welch_p(values[first, metric], values[second, metric])
                for row in out[-len(spec.all_models):]:
                    row[f"{metric}_p"] = p if row["model"] in (first, second) else math.nan
    return pd.DataFrame(out)


# --- rendering -----------------------------------------------------------------------------------

def _as_printed(v: float) -> str:
    """A paper loss as the paper prints it: one decimal (17.0, 3.6), two where it has two (92.11)."""
    return f"{v:.1f}" if round(v, 1) == v else f"{v:.2f}"


def _cell(mean: float, std: float, metric: str, paper: bool = False) -> str:
    """`mean ± std` with 2 decimals below 10 and 1 above (the paper's values as it prints them)."""
    if not math.isfinite(mean):
        return DASH
    if metric == "success":
        return f"{mean:.0f}%"   # the paper's rates are multiples of 5%
    if paper:
        return f"{_as_printed(mean)} ± {_as_printed(std)}" if math.isfinite(std) else _as_printed(mean)
    digits = 2 if abs(mean) < 10 else 1
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if math.isfinite(std) else f"{mean:.{digits}f}"


def _p(p: float) -> str:
    if not math.isfinite(p):
        return DASH
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def _seeds(row) -> str:
    text = f"{row['n_ok']}/{row['seeds']}"
    return text + (f" ({row['n_failed']} failed)" if row["n_failed"] else "")


def table_rows(summary: pd.DataFrame, spec: TableSpec) -> list[list[str]]:
    """The display rows (Σ, model, seeds, then ours | paper per metric), with a p-value row per
    noise level after the compared models."""
    lines = []
    for noise in spec.noise:
        block = summary[summary["noise"].map(noise_label) == noise_label(noise)]
        for i, (_, row) in enumerate(block.iterrows()):
            cells = [noise_label(noise), MODEL_LABELS.get(row["model"], row["model"]), _seeds(row)]
            for metric in METRICS:
                cells += [_cell(row[f"{metric}_mean"], row[f"{metric}_std"], metric),
                          _cell(row[f"paper_{metric}_mean"], row[f"paper_{metric}_std"], metric, True)
                          if row["role"] == "compared" else ""]
            lines.append(cells)
            if len(spec.models) >= 2 and i == len(spec.models) - 1:
                first, second = (MODEL_LABELS.get(m, m) for m in spec.models[:2])
                label = f"Welch p, {first} vs {second}"
                p_row = [noise_label(noise), label, ""]
                for metric in METRICS:
                    p_row += [_p(row[f"{metric}_p"]), ""]
                lines.append(p_row)
    return lines


HEADER = ["Σ", "model", "seeds"] + [x for m in METRICS for x in (TITLES[m], "paper")]


def counts(summary: pd.DataFrame) -> dict[str, int]:
    n_ok, n_failed = int(summary["n_ok"].sum()), int(summary["n_failed"].sum())
    return {"ok": n_ok, "failed": n_failed, "missing": int(summary["n_missing"].sum()),
            "expected": int(summary["seeds"].sum())}


def note(spec: TableSpec, summary: pd.DataFrame) -> str:
    c = counts(summary)
    return (f"{spec.env}, profile {spec.profile}, seeds 0..{spec.seeds - 1}: {c['ok']}/"
            f"{c['expected']} runs finished, {c['failed']} failed, {c['missing']} missing. Cells: "
            f"mean ± std (ddof 1) over the seeds that finished with status ok; failed seeds are "
            f"counted in the seeds column, never averaged in; success: % of those runs' episodes "
            f"that succeeded; Welch p: two-sided, unequal variances. paper: the paper's Table "
            f"{spec.table} (20 runs); absolute planning losses depend on each implementation's Q "
            f"and R (README).")


def to_markdown(summary: pd.DataFrame, spec: TableSpec) -> str:
    lines = [f"### Table {spec.table}: {spec.title}", "", note(spec, summary), "",
             "| " + " | ".join(HEADER) + " |",
             "|" + "|".join(["---:", ":---", "---:"] + ["---:"] * (len(HEADER) - 3)) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in table_rows(summary, spec)]
    return "\n".join(lines) + "\n"


def _tex(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("%", r"\%"), ("_", r"\_"), ("&", r"\&"),
                 ("±", r"$\pm$"), ("—", "--"), ("<", r"$<$"), ("Σ", r"$\Sigma$")):
        text = text.replace(a, b)
    return text


def to_latex(summary: pd.DataFrame, spec: TableSpec) -> str:
    """A booktabs table in the paper's layout (needs \\usepackage{booktabs})."""
    metric_heads = " & ".join(rf"\multicolumn{{2}}{{c}}{{{TITLES[m]}}}" for m in METRICS)
    rules = " ".join(rf"\cmidrule(lr){{{4 + 2 * i}-{5 + 2 * i}}}" for i in range(len(METRICS)))
    lines = [r"\begin{table*}[t]", r"\centering\small",
             rf"\caption{{{_tex(f'{spec.title}. ' + note(spec, summary))}}}",
             rf"\label{{tbl:{spec.name}}}",
             r"\begin{tabular}{c l c " + "r r " * len(METRICS) + "}", r"\toprule",
             rf"$\Sigma$ & model & seeds & {metric_heads} \\", rules,
             " & & & " + " & ".join(["ours & paper"] * len(METRICS)) + r" \\", r"\midrule"]
    previous = None
    for cells in table_rows(summary, spec):
        if previous is not None and cells[0] != previous:
            lines.append(r"\midrule")
        shown = [""] + cells[1:] if cells[0] == previous else cells
        previous = cells[0]
        lines.append(" & ".join(_tex(c) for c in shown) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table*}"]
    return "\n".join(lines) + "\n"


# --- build ---------------------------------------------------------------------------------------

@dataclass
class Built:
    spec: TableSpec
    summary: pd.DataFrame
    markdown: str
    paths: list[Path]

    def summary_line(self) -> str:
        c = counts(self.summary)
        where = ", ".join(str(p) for p in self.paths)
        text = (f"{self.spec.name}: {c['ok']}/{c['expected']} runs finished, {c['failed']} failed, "
                f"{c['missing']} missing (profile {self.spec.profile}) -> {where}")
        if c["missing"] or c["failed"]:
            text += (f"; `rce-bench sweep experiment={self.spec.name} profile={self.spec.profile}` "
                     f"does what is missing")
        return text


def build(spec: TableSpec, results_dir: str | Path) -> Built:
    """Collect every run, save the tidy frame (results/runs.csv) and the table's md, csv, tex."""
    frame = collect(results_dir)
    summary = summarise(frame, spec)
    out = Path(results_dir) / "tables"
    markdown = to_markdown(summary, spec)
    paths = [save_tidy(frame, results_dir), out / f"{spec.name}.md", out / f"{spec.name}.csv",
             out / f"{spec.name}.tex"]
    atomic_write_text(paths[1], markdown)
    atomic_write_text(paths[2], summary.to_csv(index=False))
    atomic_write_text(paths[3], to_latex(summary, spec))
    return Built(spec, summary, markdown, paths)
