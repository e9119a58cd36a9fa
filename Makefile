# `make console` and `make test` create .venv and install the project on a fresh machine;
# the install is skipped when pyproject.toml has not changed since the last one.
PY ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: console test bench lint clean

$(STAMP): pyproject.toml
	@if test -x $(VENV)/bin/python; then echo "updating $(VENV) (pyproject.toml changed)…"; \
	else echo "setting up $(VENV) (first run, about 2 minutes)…"; fi
	@test -x $(VENV)/bin/python || $(PY) -m venv $(VENV) || python3 -m venv $(VENV)
	@$(VENV)/bin/python -m pip install -q --upgrade pip
	@$(VENV)/bin/python -m pip install -q -e '.[all,test]'
	@touch $(STAMP)
	@echo "$(VENV) is ready"

console: $(STAMP)
	$(VENV)/bin/teleop console

# mypy's settings are in pyproject.toml.
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(VENV)/bin/python -m pytest -q

bench: $(STAMP)
	for b in bench/*.py; do $(VENV)/bin/python $$b || exit 1; done

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
