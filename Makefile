# Two set-up commands on a fresh machine: `make repro` (the pipeline on the embedded default) and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# DVC runs each stage's `python -m stages.X` through the shell: the venv's python must come first on PATH.
export PATH := $(abspath $(BIN)):$(PATH)

.PHONY: repro test smoke bench bench-report bench-env browser gpu-check venv lock clean-venv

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

# Two workers (pytest-xdist), one test file each at a time; tests/conftest.py hands out the slow files first.
test: $(STAMP) browser
	$(BIN)/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder

# The review page's test drives a real headless browser: Debian's chromium (playwright, in the venv, only talks to it;
# it downloads no browser). Installed here where it is missing and we may (root); elsewhere the test says it skips,
# unless AOTDEPTH_REQUIRE_BROWSER=1 (as CI sets) makes a missing browser a failure.
CHROMIUM ?= /usr/bin/chromium
browser:
	@if [ -x "$(CHROMIUM)" ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	else echo "make: $(CHROMIUM) not found and not root: the review page's browser test will skip"; fi

smoke: $(STAMP)
	$(BIN)/python -m tests.smoke

# The speed and memory targets, each measured side by side with its reference in one run (minutes each), in one
# sitting: every bench writes its record to results/bench/ named with the sitting (BENCH_SITTING, its start), the
# reference calibration opens and closes it, and bench.report regenerates docs/BENCHMARKS.md's table from them.
BENCH_OUT := results/bench
bench: export BENCH_SITTING := $(shell date -u +%Y-%m-%dT%H:%M:%SZ)
bench: $(STAMP) bench-env
	$(BIN)/python -m bench.bench_reference --channels-last --record $(BENCH_OUT)/bench_reference.json
	$(BIN)/python -m bench.bench_ingest --record $(BENCH_OUT)/bench_ingest.json
	$(BIN)/python -m bench.bench_shards --record $(BENCH_OUT)/bench_shards.json
	$(BIN)/python -m bench.bench_shards --images aot-size --count 40 --samples-per-shard 10 \
		--record $(BENCH_OUT)/bench_shards-aot-size.json
	$(BIN)/python -m bench.bench_download --record $(BENCH_OUT)/bench_download.json
	$(BIN)/python -m bench.bench_download --files 80 --size-kb 2560 --record $(BENCH_OUT)/bench_download-large.json
	$(BIN)/python -m bench.bench_fitness --record $(BENCH_OUT)/bench_fitness.json
	$(BIN)/python -m bench.bench_fitness --bootstrap 1000 --frames 375 --detections 5000 --flights 5 \
		--record $(BENCH_OUT)/bench_fitness-bootstrap.json
	$(BIN)/python -m bench.bench_train --record $(BENCH_OUT)/bench_train.json
	$(BIN)/python -m bench.bench_compile --record $(BENCH_OUT)/bench_compile.json
	$(BIN)/python -m bench.bench_inference --detections 10 100 --record $(BENCH_OUT)/bench_inference.json
	$(BIN)/python -m bench.bench_decode --record $(BENCH_OUT)/bench_decode.json
	$(BIN)/python -m bench.bench_coverage --record $(BENCH_OUT)/bench_coverage.json
	$(BIN)/python -m bench.calibration --readings 3 --record $(BENCH_OUT)/calibration.json
	$(BIN)/python -m bench.report

# docs/BENCHMARKS.md's table again from the records in results/bench/ (no bench runs).
bench-report: $(STAMP)
	$(BIN)/python -m bench.report

# The reference of bench_reference (Megvii's YOLOX 0.3.0), bench-only and never in $(VENV): its source package is
# unpacked, not installed, because its setup.py always compiles a C++ COCO-eval op that training never uses (and
# that needs a compiler); bench_reference puts the unpacked tree, the two small pure-Python packages it imports
# (loguru, thop) and bench/reference_shims (a stand-in for torchvision, which cannot sit beside our torch) on
# sys.path. --no-build-isolation: reading its metadata runs setup.py, which imports torch (the venv's).
BENCH_ENV := .bench-env
YOLOX     := yolox-0.3.0
$(BENCH_ENV)/.ready: $(STAMP)
	rm -rf $(BENCH_ENV)
	$(BIN)/pip download --quiet --no-deps --no-build-isolation --no-binary yolox -d $(BENCH_ENV)/dist yolox==0.3.0
	tar -xzf $(BENCH_ENV)/dist/$(YOLOX).tar.gz -C $(BENCH_ENV)
	$(BIN)/pip install --quiet --no-deps --target $(BENCH_ENV)/site loguru==0.7.3 thop==0.1.1.post2209072238
	touch $@

bench-env: $(BENCH_ENV)/.ready

gpu-check: $(STAMP)
	$(BIN)/python -m bench.bench_gpu

lock: $(STAMP)
	$(BIN)/pip freeze --all --exclude-editable | grep -v '^aotdepth' > requirements.lock

clean-venv:
	rm -rf $(VENV)
