# Fresh-machine entry points. `make demo` sets up and runs the estimator on the bundled sample;
# `make test` sets up and runs every test. Both are idempotent: a second run installs nothing.

PYTHON ?= $(shell command -v python3.11 || command -v python3.12 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.installed-bench
PYTEST_ARGS ?=

.PHONY: venv test demo bench lint clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	@rm -f $(STAMP)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	$(PY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	@# setup.cfg installs executables where `ros2 run` looks (lib/<pkg>); link them into bin/.
	@for f in $(VENV)/lib/orientation_estimator/*; do ln -sf ../lib/orientation_estimator/$$(basename $$f) $(VENV)/bin/; done
	@touch $(STAMP)

$(BENCH_STAMP): $(STAMP) bench/requirements.txt
	$(PY) -m pip install --disable-pip-version-check -q -r bench/requirements.txt
	@touch $(BENCH_STAMP)

test: $(STAMP)
	$(PY) -m pytest test $(PYTEST_ARGS)

demo: $(STAMP)
	$(PY) -m orientation_estimator.tools.demo

bench: $(BENCH_STAMP)
	$(PY) bench/accuracy.py
	$(PY) bench/cost.py

lint: $(STAMP)
	$(PY) -m pytest test/test_lint.py

clean:
	rm -rf $(VENV) build install log
