# The two commands of the quick start: `make demo` and `make test`.
# Each creates .venv if missing and installs the project into it, torch (CPU build) first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test install bench clean

$(STAMP): pyproject.toml tests/foxglove_client/package-lock.json
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[test,tflite]' torch==2.13.0
	$(BIN)/python -m pip install --quiet --no-deps MAVProxy==1.8.75
	npm ci --prefix tests/foxglove_client --no-audit --no-fund --loglevel=error
	touch $(STAMP)

install: $(STAMP)

# The demo flies as a real vehicle would: the sensor estimator on typical sensor noise;
# `make demo ESTIMATOR=truth` flies on the simulator's state (the paper's assumption).
ESTIMATOR ?= sensors
demo: $(STAMP)
	$(BIN)/vectorpilot fly missions/paper_tour.plan --vehicle tiltrotor --estimator $(ESTIMATOR) --out out/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/vectorpilot bench env

clean:
	rm -rf $(VENV) out build *.egg-info
