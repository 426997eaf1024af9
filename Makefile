# The two commands of the README: `make demo` and `make test`.
# Both create the virtual environment .venv when it is missing, from pyproject.toml.
# `make locked` builds .venv from requirements.lock instead: the exact versions (with hashes)
# that produced results/; `make test-locked` runs the suite in such an environment (.venv-locked).
PYTHON ?= $(shell command -v python3.13 2>/dev/null || command -v python3)
VENV := .venv
STAMP := $(VENV)/.installed
LOCKED := .venv-locked
CHECK_PY = @$(1)/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 13), "jdr needs Python 3.13 (bpy 5.3 wheels), got " + sys.version'

.PHONY: demo test venv locked test-locked clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(call CHECK_PY,$(VENV))
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/python -m benchmark.demo

test: $(STAMP)
	$(VENV)/bin/python -m pytest

# The locked environment: every package at the version of requirements.lock, checked by hash.
locked:
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(call CHECK_PY,$(VENV))
	$(VENV)/bin/python -m pip install --quiet --require-hashes -r requirements.lock
	$(VENV)/bin/python -m pip install --quiet --no-deps -e .
	$(VENV)/bin/python -m pip check
	@touch $(STAMP)

test-locked:
	@test -x $(LOCKED)/bin/python || $(PYTHON) -m venv $(LOCKED)
	$(call CHECK_PY,$(LOCKED))
	$(LOCKED)/bin/python -m pip install --quiet --require-hashes -r requirements.lock
	$(LOCKED)/bin/python -m pip install --quiet --no-deps -e .
	$(LOCKED)/bin/python -m pip check
	$(LOCKED)/bin/python -m pytest -q

clean:
	rm -rf $(VENV) $(LOCKED) .pytest_cache
