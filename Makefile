# Two commands a new user needs: `make demo` (the main job on its small default) and `make test`.
SHELL := /bin/bash
PY311 ?= python3.11
VENV := .venv
PHYRE_VENV := .venv-phyre

.PHONY: setup test test-fast demo demo-nbody clean-venv

setup: $(VENV)/.installed $(PHYRE_VENV)/.installed

# Re-installs only when pyproject.toml or constraints.txt changes; a second `make setup` is a no-op.
$(VENV)/.installed: pyproject.toml constraints.txt
	@command -v $(PY311) >/dev/null || { echo "error: $(PY311) not found; install Python 3.11 or pass PY311=/path/to/python3.11" >&2; exit 1; }
	test -x $(VENV)/bin/python || $(PY311) -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -c constraints.txt -e .
	touch $@

$(PHYRE_VENV)/.installed: scripts/find_python39.sh constraints-phyre.txt
	test -x $(PHYRE_VENV)/bin/python || "$$(bash scripts/find_python39.sh)" -m venv $(PHYRE_VENV)
	$(PHYRE_VENV)/bin/pip install -q --upgrade pip
	$(PHYRE_VENV)/bin/pip install -q -c constraints-phyre.txt phyre==0.2.2
	touch $@

test: setup
	$(VENV)/bin/python -m pytest -q --durations=15 tests

test-fast: setup
	$(VENV)/bin/python -m pytest -q -m "not slow" tests

demo: setup
	$(VENV)/bin/python scripts/demo.py

demo-nbody: setup
	$(VENV)/bin/python scripts/demo_nbody.py

clean-venv:
	rm -rf $(VENV) $(PHYRE_VENV)
