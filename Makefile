# Two commands do everything on a fresh clone: `make run` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
DATA ?= ../shared/datasets

.PHONY: run test lint lock evaluate bench clean

# The service needs only the runtime dependencies (no torch, no matplotlib); the Python client
# (clients/python, its own distribution) is installed beside it for `ionet replay`. Tests add
# the dev and train extras.
$(BIN)/.runtime: pyproject.toml clients/python/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -U pip
	$(BIN)/pip install -q -e ./clients/python -e .
	touch $@

$(BIN)/.dev: $(BIN)/.runtime
	$(BIN)/pip install -q -e '.[dev,train,plots]'
	touch $@

run: $(BIN)/.runtime
	$(BIN)/ionet serve

test: lint
	$(BIN)/pytest -q

lint: $(BIN)/.dev
	$(BIN)/ruff check service clients tests benchmarks
	$(BIN)/ruff format --check service clients tests benchmarks
	$(BIN)/mypy service clients

# The image's pinned, hash-checked dependencies (the Dockerfile installs exactly these).
lock: $(BIN)/.dev
	$(BIN)/uv pip compile pyproject.toml --universal --python-version 3.11 --generate-hashes \
		--quiet -o requirements.lock
	$(BIN)/uv pip compile requirements-build.in --python-version 3.11 --generate-hashes \
		--quiet -o requirements-build.lock

evaluate: $(BIN)/.runtime
	$(BIN)/ionet evaluate --method ionet,pdr,sins,still --data $(DATA) --split test

# One replica per core behind nginx (deploy/nginx/ionet.conf), as a box is best deployed;
# REPLICAS=1 for the one process (no nginx needed). stream_load measures latency against N,
# so it admits every device; overload keeps the default capacity.
REPLICAS ?= $(shell nproc)
bench: $(BIN)/.dev
	$(BIN)/pip install -q -e '.[bench]'
	IONET_MAX_SESSIONS=400 $(BIN)/python -m benchmarks.stream_load --replicas $(REPLICAS)
	$(BIN)/python -m benchmarks.overload --replicas $(REPLICAS)

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .mypy_cache
