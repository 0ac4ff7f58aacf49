"""Kill-and-resume check on a real sweep: kill it at random moments, rerun, compare.

    rce-bench chaos [--kills 3] [--seed 0] [--keep DIR] [SWEEP OVERRIDES ...]

Runs the sweep (default: `experiment=table1 profile=smoke`) once uninterrupted as the reference,
then again in a fresh results folder killed with SIGKILL (the whole process group, launcher
workers included) at N random moments, then once more to completion. Passes when the killed
sweep ends with exactly the reference's runs, all `status: ok`, no `*.partial` left, and the same
metrics (timings aside). Exit code 0 on pass, 1 on a difference.
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.config import InputError
from bench.runs import rundirs
TIMING_KEYS = ("train_seconds", "plan_seconds", "data_seconds", "versions", "files")


def sweep_cmd(results: Path, overrides: list[str]) -> list[str]:
    return [sys.executable, "-m", "bench.cli", "sweep", *overrides, f"results_dir={results}"]


def run_sweep(results: Path, overrides: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(sweep_cmd(results, overrides), check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def killed_sweep(results: Path, overrides: list[str], after: float) -> None:
    proc = subprocess.Popen(sweep_cmd(results, overrides), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        proc.wait(timeout=after)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def runs(results: Path) -> dict[str, dict]:
    out = {}
    for folder in rundirs.run_folders(results):
        metrics = rundirs.load_metrics(folder.path)
        out[str(folder.path.relative_to(results))] = {k: v for k, v in metrics.items()
                                                      if k not in TIMING_KEYS}
    return out


def arguments(parser: argparse.ArgumentParser) -> None:
    """`rce-bench chaos`'s options (bench.cli parses them)."""
    parser.add_argument("--kills", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep", type=Path, default=None, help="work folder (default: a temp dir)")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                        help="the sweep's overrides (default: experiment=table1 profile=smoke)")


def run(args: argparse.Namespace) -> int:
    if args.kills < 0:
        raise InputError(f"--kills must be >= 0, not {args.kills}")
    overrides = args.overrides or ["experiment=table1", "profile=smoke"]
    work = args.keep or Path(tempfile.mkdtemp(prefix="rce-chaos-"))
    rng = random.Random(args.seed)
    print(f"reference sweep: {' '.join(overrides)} -> {work / 'reference'}", flush=True)
    ref_seconds = run_sweep(work / "reference", overrides)
    reference = runs(work / "reference")
    print(f"  {len(reference)} runs in {ref_seconds:.0f} s", flush=True)
    for i in range(args.kills):
        after = rng.uniform(0.05, 0.9) * ref_seconds
        killed_sweep(work / "killed", overrides, after)
        print(f"kill {i + 1}/{args.kills} after {after:.1f} s: {len(runs(work / 'killed'))} runs done",
              flush=True)
    run_sweep(work / "killed", overrides)
    killed = runs(work / "killed")
    partial = sorted(str(p) for p in rundirs.runs_root(work / "killed").rglob("*" + rundirs.PARTIAL))
    missing, extra = sorted(set(reference) - set(killed)), sorted(set(killed) - set(reference))
    differ = sorted(k for k in set(reference) & set(killed) if reference[k] != killed[k])
    failed = sorted(k for k, m in killed.items() if m.get("status") != "ok")
    print(f"killed sweep: {len(killed)} runs; missing {len(missing)}, extra {len(extra)}, "
          f"partial {len(partial)}, failed {len(failed)}, metrics differing {len(differ)}")
    for name, items in (("missing", missing), ("extra", extra), ("partial", partial),
                        ("failed", failed), ("differing", differ)):
        for item in items[:5]:
            print(f"  {name}: {item}")
    ok = not (missing or extra or partial or failed or differ)
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1

