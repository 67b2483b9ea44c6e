# Two commands bring a fresh machine from nothing to running: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test system lint format typecheck pytest bench clean

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) on PATH"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[sim,ocl,ros,bench,dev,viz]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/arte demo --out runs/demo

test: system lint typecheck pytest

# ROS1 from Debian's packages for the node's tests: installed where we are root (or have
# passwordless sudo); otherwise one line says what skips and how to enable it.
system:
	@scripts/system-packages.sh

lint: $(STAMP)
	$(BIN)/ruff check src tests examples
	$(BIN)/ruff format --check src tests examples

format: $(STAMP)
	$(BIN)/ruff format src tests examples
	$(BIN)/ruff check --fix src tests examples

typecheck: $(STAMP)
	$(BIN)/mypy

# Two workers (CI's 2 cores); the ROS and Ray tests each stay on one worker (xdist_group).
# A crashed worker fails its test and is replaced, so the rest still run (tests/conftest.py
# fails the run if fewer tests ran than were collected); the 15 slowest are listed.
PYTEST_WORKERS ?= 2
pytest: $(STAMP)
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup --max-worker-restart=50 \
		--durations=15

bench: $(STAMP)
	$(BIN)/arte bench mapping

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache
