# Two commands work on a fresh machine: `make demo` and `make test`. Both set up first.
PYTHON ?= python3
VENV := .venv
GATEWAY_VENV := .venv-gateway
BIN := $(VENV)/bin
GBIN := $(GATEWAY_VENV)/bin
DEMO_DIR ?= demo-out
PYTEST_ARGS ?=
# the gateway's dependencies at the versions deploy/install.sh installs (make constraints)
CONSTRAINTS := deploy/gateway-constraints.txt

.PHONY: setup demo test test-deps lint typecheck pytest gateway-test gateway-fuzz cpu-tests clean chromium faketime \
	systemd-tools rtsp-server constraints

# The full developer environment: gateway, trainer, simulator and dev tools.
setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml $(CONSTRAINTS)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet --constraint $(CONSTRAINTS) -e '.[train,sim,dev]'
	touch $@

# The gateway environment as installed on site: the base package (no torch) plus test tools.
$(GATEWAY_VENV)/.installed: pyproject.toml $(CONSTRAINTS)
	test -x $(GBIN)/python || $(PYTHON) -m venv $(GATEWAY_VENV)
	$(GBIN)/pip install --quiet --upgrade pip
	$(GBIN)/pip install --quiet --constraint $(CONSTRAINTS) -e '.[dev]'
	touch $@

# Renew the pins: the base package alone in a fresh environment, frozen (then run make test).
constraints:
	rm -rf build/constraints-venv
	$(PYTHON) -m venv build/constraints-venv
	build/constraints-venv/bin/pip install --quiet .
	{ sed -n '/^#/p' $(CONSTRAINTS); build/constraints-venv/bin/pip freeze --exclude nerfoot; } \
		> $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)
	rm -rf build/constraints-venv

demo: setup
	$(BIN)/nerfoot demo --out $(DEMO_DIR)

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

typecheck: setup
	$(BIN)/mypy

# Every test runs once: here all but the gateway's quick and process tests, which run in
# the torch-free gateway environment below (the stricter place for them).
pytest: setup chromium faketime systemd-tools rtsp-server
	$(BIN)/pytest -m "(not gateway or (slow and not process)) and not clockless and not cpu" $(PYTEST_ARGS)

# The tests that are pure CPU and time nothing: those that prove a result indifferent to
# the clock and the machine's load (`clockless`: the trainer's determinism) and the other
# CPU-bound ones (`cpu`: the capture tools, generated robots). `make test` runs them beside
# the main suite at the lowest priority, as the gateway's fuzz targets, on the core that
# suite leaves idle while it waits on real time.
cpu-tests: setup
	nice -n 19 $(BIN)/pytest -m "clockless or cpu" $(PYTEST_ARGS)

# Headless Chromium for the edge live-view test (Debian package; the test skips without it).
chromium:
	@command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium) \
		|| echo "chromium not installed: the live-view browser test will be skipped"

# systemd-analyze for the unit checks (tests/deploy; Debian package systemd, skipped without).
systemd-tools:
	@command -v systemd-analyze >/dev/null || (apt-get update -qq && apt-get install -y -qq systemd) \
		|| echo "systemd not installed: the unit checks will be skipped"

# GStreamer's RTSP server and x264 for the camera stream test, run by Debian's own Python
# (tests/edge/rtsp_server.py; Debian packages, the test skips without them).
RTSP_PACKAGES := gir1.2-gst-rtsp-server-1.0 gstreamer1.0-plugins-base gstreamer1.0-plugins-good \
	gstreamer1.0-plugins-ugly python3-gi
rtsp-server:
	@dpkg -s $(RTSP_PACKAGES) >/dev/null 2>&1 \
		|| (apt-get update -qq && apt-get install -y -qq --no-install-recommends $(RTSP_PACKAGES)) \
		|| echo "GStreamer's RTSP server not installed: the RTSP stream test will be skipped"

# libfaketime for the soak's clock-step fault (Debian package; the soak and its test run
# without it, the step skipped).
faketime:
	@ls /usr/lib/*/faketime/libfaketime.so.1 >/dev/null 2>&1 \
		|| (apt-get update -qq && apt-get install -y -qq faketime) \
		|| echo "faketime not installed: the soak's clock-step fault will be skipped"

# The gateway's tests where torch is not installed at all: every quick one, and of the slow
# ones those that run `nerfoot` as a process (the daemon end to end, under systemd,
# reloading); the other slow ones run in the main environment (`pytest` above), so each
# test runs once. Fuzz targets at 10^4 cases here too (tests/fuzzing.py).
gateway-test: $(GATEWAY_VENV)/.installed systemd-tools
	$(GBIN)/python -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('torch') is not None)"
	$(GBIN)/pytest -m "gateway and (not slow or process) and not fuzz" $(PYTEST_ARGS)

# The gateway's fuzz targets: pure CPU and no timing, so `make test` runs them beside the
# main suite at the lowest priority, on the core that suite leaves idle while it waits on
# real time (it averages under one of CI's two); nothing timed there gives way to them.
gateway-fuzz: $(GATEWAY_VENV)/.installed
	nice -n 19 $(GBIN)/pytest -m "gateway and fuzz" $(PYTEST_ARGS)

# The type check beside the installs (mypy is CPU, they wait on disk and the registries),
# the installs one at a time (apt takes one lock); then the suites side by side.
test: lint
	$(MAKE) --no-print-directory --output-sync=target -j2 typecheck test-deps
	$(MAKE) --no-print-directory --output-sync=target -j3 pytest gateway-fuzz cpu-tests
	$(MAKE) --no-print-directory gateway-test

test-deps:
	$(MAKE) --no-print-directory chromium faketime systemd-tools rtsp-server $(GATEWAY_VENV)/.installed

clean:
	rm -rf $(VENV) $(GATEWAY_VENV) $(DEMO_DIR) .mypy_cache .ruff_cache .pytest_cache
