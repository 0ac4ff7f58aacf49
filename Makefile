# rce-bench: set-up, tests and runs. `make help` lists the targets.
PY ?= python3
PIP ?= $(PY) -m pip
EGL_PKGS := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1
export MUJOCO_GL ?= egl
# the paper's tables: PROFILE=quick (default; 5 seeds, 100 epochs, the conv domains smaller:
# hours on 2 CPUs), paper the faithful reproduction (20 seeds, 500 epochs: days on 2 CPUs, its
# size and estimate printed first), smoke a seconds-long check
PROFILE ?= quick
JOBS ?=                      # parallel runs (joblib); empty: one per core
SWEEP_ARGS ?=                # more overrides, e.g. hydra/launcher=slurm device=cuda
TABLES := table1 table2 table3 table4

.PHONY: help install lock upgrade egl test smoke bench gpu-check tables $(TABLES)
help:
	@echo "make install   set up: EGL libraries (apt, if missing), CPU torch 2.13.0 (if no torch), then every"
	@echo "               dependency at its version in requirements.lock, and rce-bench itself (editable)"
	@echo "make lock      requirements.lock again from pyproject.toml's ranges (keeps the pins that still fit)"
	@echo "make upgrade   the newest versions the ranges allow: installed, tested, then written to the lock"
	@echo "make test      the import contract (lint-imports), then the test suite (pytest)"
	@echo "make smoke     one tiny end-to-end run per model on planar"
	@echo "make bench     the benchmark: results/bench/<host>-<date>.json (BENCH_ARGS='parts=train env=planar ...')"
	@echo "make gpu-check on a GPU machine, one call of a few minutes: smoke runs, a planar paper run, 2 epochs"
	@echo "               of cart-pole and arm at profile paper, samples/s vs the bf16 peak, the tables' estimated time"
	@echo "               (DEVICE=cpu GPU_CHECK_ARGS='n_train=64 ...' checks the script here)"
	@echo "make table1    the paper's Table 1 (planar): sweep, then results/tables/table1_<profile>.{md,csv,tex}"
	@echo "               (table2 pendulum, table3 cartpole, table4 arm; 'make tables': all four)"
	@echo "               PROFILE=quick (default: 5 seeds, fewer epochs) | paper (days on 2 CPUs) | smoke"
	@echo "               JOBS=N parallel runs; SWEEP_ARGS='hydra/launcher=slurm ...' for a cluster"

# Every dependency, direct and transitive, at the exact version of requirements.lock (made by
# pip-compile from pyproject.toml's ranges; `make upgrade` moves it). torch first: the CPU
# build 2.13.0, which these machines serve from local disk (any other torch pulls a CUDA build).
LOCK := requirements.lock
PIP_COMPILE = $(PY) -m piptools compile --quiet --allow-unsafe --extra dev --strip-extras --no-emit-index-url \
	--no-emit-find-links --constraint constraints.in pyproject.toml
install: egl
	@$(PY) -c "import torch" 2>/dev/null || $(PIP) install torch==2.13.0
	$(PIP) install -r $(LOCK)
	$(PIP) install --no-deps -e .

# the lock again from pyproject.toml, keeping every pin that still fits (after editing a range)
lock:
	@$(PY) -c "import piptools" 2>/dev/null || $(PIP) install 'pip-tools>=7.4,<8'
	CUSTOM_COMPILE_COMMAND="make lock" $(PIP_COMPILE) --output-file $(LOCK)

# a deliberate upgrade: the newest versions the ranges allow, installed and tested, and only
# then written to the lock (on failure the lock is unchanged and the candidate kept beside it)
upgrade:
	@$(PY) -c "import piptools" 2>/dev/null || $(PIP) install 'pip-tools>=7.4,<8'
	cp $(LOCK) $(LOCK).new
	CUSTOM_COMPILE_COMMAND="make lock" $(PIP_COMPILE) --upgrade --output-file $(LOCK).new
	$(PIP) install -r $(LOCK).new && $(PIP) install --no-deps -e .
	@if $(MAKE) --no-print-directory test; then mv $(LOCK).new $(LOCK); \
	  echo "$(LOCK) upgraded (git diff $(LOCK) shows what moved)"; \
	else echo "the tests fail with the upgraded versions: $(LOCK) is unchanged, the candidate is $(LOCK).new; make install goes back"; exit 1; fi

# MuJoCo renders headless through EGL (Mesa llvmpipe on a CPU-only machine)
egl:
	@missing=$$(for p in $(EGL_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing EGL libraries: $$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

# the import contract (pyproject.toml, import-linter), then the tests; lint-imports beside $(PY)
LINT_IMPORTS = $(shell $(PY) -c "import os, sys; print(os.path.join(os.path.dirname(sys.executable), 'lint-imports'))")
test:
	$(LINT_IMPORTS) --no-cache
	$(PY) -m pytest

smoke:
	for m in rce e2c oracle random; do rce-bench run model=$$m env=planar profile=smoke || exit 1; done

# The benchmark (bench/tools/perf.py): every part on every env takes about half an hour on 2 CPUs, most
# of it the conv nets and the profile=paper end-to-end run; BENCH_ARGS narrows it.
BENCH_ARGS ?=
bench:
	rce-bench perf $(BENCH_ARGS)

# The one call a session holding a GPU makes (bench/tools/gpu_check.py); DEVICE=cpu runs it here
DEVICE ?= cuda
GPU_CHECK_ARGS ?=
gpu-check:
	$(PY) -m bench.cli gpu-check device=$(DEVICE) $(GPU_CHECK_ARGS)

# Each table: the grid's size and time estimate, the sweep (resumable: rerun to finish a killed
# one), then the table from whatever runs exist, even when some runs failed.
$(TABLES):
	@status=0; \
	rce-bench sweep experiment=$@ profile=$(PROFILE) $(if $(strip $(JOBS)),hydra.launcher.n_jobs=$(strip $(JOBS))) $(SWEEP_ARGS) || status=$$?; \
	if [ $$status -ne 2 ]; then rce-bench table $@ profile=$(PROFILE) $(if $(findstring results_dir=,$(SWEEP_ARGS)),$(filter results_dir=%,$(SWEEP_ARGS))); fi; \
	exit $$status

# all four: first every grid's size and estimate, then the sweeps one after another
tables:
	@for t in $(TABLES); do rce-bench sweep --dry-run experiment=$$t profile=$(PROFILE) $(SWEEP_ARGS) || exit $$?; done
	@status=0; for t in $(TABLES); do $(MAKE) --no-print-directory $$t || status=1; done; exit $$status
