# Two entry points for a fresh machine: `make demo` and `make test`.
# Both first run `make install`, which creates or refreshes .venv in the repo root.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= out

.PHONY: install demo test lint bench fixtures clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml Makefile
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# CPU torch from this disk; any looser torch requirement pulls a multi-GB CUDA build.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

demo: install
	$(BIN)/rlslam-demo --out $(OUT)

lint: install
	$(BIN)/ruff check rlslam tests benchmarks
	$(BIN)/ruff format --check rlslam tests benchmarks
	$(BIN)/mypy

test: install lint
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python benchmarks/slam.py
	$(BIN)/python benchmarks/sim.py
	$(BIN)/python benchmarks/env.py
	$(BIN)/python benchmarks/train.py
	$(BIN)/python benchmarks/link.py
	$(BIN)/python benchmarks/frontier_sweep.py --workers 2
	$(BIN)/rlslam-eval table --planners frontier random --episodes 3 \
		--out benchmarks/results/table1.md --json benchmarks/results/frontier_table.json

# Re-record the replay regression fixtures after an intended change of SLAM, planner or
# simulator output; `git diff tests/replay/*.info.txt` shows what changed.
fixtures: install
	$(BIN)/rlslam-replay record-fixtures

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
