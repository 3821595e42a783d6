# Fresh-machine entry points. `make demo` sets up and runs the estimator on the bundled sample;
# `make test` sets up and runs every test. Both are idempotent: a second run installs nothing.

PYTHON ?= $(shell command -v python3.11 || command -v python3.12 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.installed-bench
PYTEST_ARGS ?=
# Exact versions of everything requirements.txt pulls in: figures and bit-for-bit claims stay
# reproducible. `make constraints` regenerates it from scratch (any pin may move); a package
# added to requirements.txt may instead be pinned by hand as pip resolves it against these.
CONSTRAINTS := constraints.txt
# tf2_msgs (for the /tf test, and publish_tf without tf2_ros) is not on PyPI: the wheel in
# ../shared/ros2-cli (or $ROS2_CLI_DIR) is installed offline when that directory has it.
ROS2_CLI_DIR ?= ../shared/ros2-cli
TF2_MSGS_WHEEL := $(wildcard $(ROS2_CLI_DIR)/wheels/ros_tf2_msgs-*.whl)
TF2_STAMP := $(if $(TF2_MSGS_WHEEL),$(VENV)/.installed-tf2_msgs)

.PHONY: venv test demo bench lint clean constraints

venv: $(STAMP) $(TF2_STAMP)

$(STAMP): requirements.txt $(CONSTRAINTS) setup.py setup.cfg package.xml
	@rm -f $(STAMP)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt -c $(CONSTRAINTS)
	$(PY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	@# setup.cfg installs executables where `ros2 run` looks (lib/<pkg>); link them into bin/.
	@for f in $(VENV)/lib/orientation_estimator/*; do ln -sf ../lib/orientation_estimator/$$(basename $$f) $(VENV)/bin/; done
	@touch $(STAMP)

# (a wheel for another Python version does not install: a warning; the /tf test then skips,
# or fails under CI=true)
$(VENV)/.installed-tf2_msgs: $(STAMP) $(TF2_MSGS_WHEEL)
	$(PY) -m pip install --disable-pip-version-check -q --no-index --no-deps $(TF2_MSGS_WHEEL) \
	  || echo 'warning: $(TF2_MSGS_WHEEL) did not install into $(VENV)'
	@touch $@

$(BENCH_STAMP): $(STAMP) bench/requirements.txt
	$(PY) -m pip install --disable-pip-version-check -q -r bench/requirements.txt
	@touch $(BENCH_STAMP)

test: $(STAMP) $(TF2_STAMP)
	$(PY) -m pytest test $(PYTEST_ARGS)

demo: $(STAMP)
	$(PY) -m orientation_estimator.tools.demo

bench: $(BENCH_STAMP)
	$(PY) bench/accuracy.py
	$(PY) bench/cost.py

lint: $(STAMP)
	$(PY) -m pytest test/test_lint.py

# A fresh venv from requirements.txt alone, frozen (pip itself excluded).
constraints:
	rm -rf .venv-constraints
	$(PYTHON) -m venv .venv-constraints
	.venv-constraints/bin/python -m pip install --disable-pip-version-check -q -r requirements.txt
	{ echo '# Exact versions for `pip install -r requirements.txt -c constraints.txt` (make venv).'; \
	  echo '# Made by `make constraints` on $(shell date -u +%Y-%m-%d) (a fresh venv from requirements.txt'; \
	  echo '# alone, pip freeze). Running it again regenerates the whole file from scratch, which'; \
	  echo '# may move any pin; to add one package, pin it by hand as pip resolves it against these.'; \
	  .venv-constraints/bin/python -m pip freeze --all --exclude-editable | grep -v '^pip=='; \
	} > $(CONSTRAINTS)
	rm -rf .venv-constraints

clean:
	rm -rf $(VENV) build install log
