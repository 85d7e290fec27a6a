# The two commands of the quick start: `make demo` and `make test`.
# Each creates .venv if missing and installs the project into it, torch (CPU build) first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test install bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/vectorpilot hover --vehicle tiltrotor --seed 1 --plot out/demo_hover.png

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/vectorpilot bench env

clean:
	rm -rf $(VENV) out build *.egg-info
