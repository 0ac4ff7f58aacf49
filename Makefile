# rce-bench: set-up, tests and runs. `make help` lists the targets.
PY ?= python3
PIP ?= $(PY) -m pip
EGL_PKGS := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1
export MUJOCO_GL ?= egl

.PHONY: help install egl test smoke
help:
	@echo "make install   set up: EGL libraries (apt, if missing), CPU torch 2.13.0 (if no torch), rce-bench[dev]"
	@echo "make test      the test suite (pytest)"
	@echo "make smoke     one tiny end-to-end run per model on planar"

install: egl
	@$(PY) -c "import torch" 2>/dev/null || $(PIP) install torch==2.13.0
	$(PIP) install -e '.[dev]'

# MuJoCo renders headless through EGL (Mesa llvmpipe on a CPU-only machine)
egl:
	@missing=$$(for p in $(EGL_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing EGL libraries: $$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

test:
	$(PY) -m pytest

smoke:
	for m in rce e2c oracle random; do rce-bench run model=$$m env=planar profile=smoke || exit 1; done
