# Two set-up commands on a fresh machine: `make repro` (the pipeline on the embedded default) and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# DVC runs each stage's `python -m stages.X` through the shell: the venv's python must come first on PATH.
export PATH := $(abspath $(BIN)):$(PATH)

.PHONY: repro test smoke bench gpu-check venv lock clean-venv

# The pinned environment (requirements.lock: every package, pip and setuptools included, torch's CPU build), then
# the project itself without re-resolving dependencies. Regenerate the lock with `make lock` after a change.
$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet -r requirements.lock
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

repro: $(STAMP)
	$(BIN)/dvc repro

test: $(STAMP)
	$(BIN)/python -m pytest

smoke: $(STAMP)
	$(BIN)/python -m tests.smoke

# The speed and memory targets, each measured side by side with its reference in one run (minutes each).
bench: $(STAMP)
	$(BIN)/python -m bench.bench_ingest
	$(BIN)/python -m bench.bench_shards
	$(BIN)/python -m bench.bench_download
	$(BIN)/python -m bench.bench_fitness
	$(BIN)/python -m bench.bench_train
	$(BIN)/python -m bench.bench_decode

gpu-check: $(STAMP)
	$(BIN)/python -m bench.bench_gpu

lock: $(STAMP)
	$(BIN)/pip freeze --all --exclude-editable | grep -v '^aotdepth' > requirements.lock

clean-venv:
	rm -rf $(VENV)
