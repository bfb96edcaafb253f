# Two commands do everything on a fresh clone: `make run` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
DATA ?= ../shared/datasets

.PHONY: run test lint evaluate train bench clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -U pip
	$(BIN)/pip install -q -e '.[dev,train]'
	touch $@

run: $(BIN)/.installed
	$(BIN)/ionet serve

test: $(BIN)/.installed lint
	$(BIN)/pytest -q

lint: $(BIN)/.installed
	$(BIN)/ruff check service clients tests benchmarks
	$(BIN)/ruff format --check service clients tests benchmarks

evaluate: $(BIN)/.installed
	$(BIN)/ionet evaluate --method pdr --data $(DATA) --split test

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
