# The verbs people type. `make run` and `make test` install what they need first.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
MOLT   := $(VENV)/bin/molt
STAMP  := $(VENV)/.installed
VIEWER_STAMP := appliance/static/vendor/.installed
LISTEN ?= 127.0.0.1:8080

.PHONY: install warmup viewer browser run test test-nano nano-venv bench bench-venv clean dist

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	$(MAKE) --no-print-directory warmup
	touch $(STAMP)

# Every Numba kernel the daemon uses (and the simulated table of `make run`) compiled into the
# cache the daemon loads (NUMBA_CACHE_DIR if set, else beside the sources), so that it arms in
# seconds and no shot waits for the JIT. The daemon warms up again at start (loading is quick).
warmup:
	$(MOLT) warmup --simulator || echo "molt warmup failed: the daemon compiles those kernels at start, before it arms"

# The phone viewer's X3D browser (X_ITE) and the API docs' Swagger UI come from the npm registry
# and are served by the box itself (nothing loads from a CDN).
viewer: $(VIEWER_STAMP)

$(VIEWER_STAMP): viewer/package.json
	cd viewer && npm install --no-audit --no-fund --loglevel=error
	rm -rf appliance/static/vendor && mkdir -p appliance/static/vendor
	cp -r viewer/node_modules/x_ite/dist appliance/static/vendor/x_ite
	mkdir -p appliance/static/vendor/swagger-ui
	cp viewer/node_modules/swagger-ui-dist/swagger-ui-bundle.js viewer/node_modules/swagger-ui-dist/swagger-ui.css \
	   viewer/node_modules/swagger-ui-dist/LICENSE appliance/static/vendor/swagger-ui/
	touch $(VIEWER_STAMP)

# A release tarball with the viewer's JavaScript inside (a Nano has no npm): the committed tree
# (git archive) plus static/vendor, as dist/molt-<version>.tar.gz. Install it on the Nano with
# `tar xzf molt-<version>.tar.gz && sudo molt-<version>/deploy/install.sh`.
VERSION := $(shell sed -n 's/^version = "\(.*\)"/\1/p' pyproject.toml | head -1)

dist: viewer
	rm -rf build/dist && mkdir -p build/dist/molt-$(VERSION) dist
	git archive --format=tar HEAD | tar -x -C build/dist/molt-$(VERSION)
	cp -rL appliance/static/vendor build/dist/molt-$(VERSION)/appliance/static/vendor
	tar -C build/dist -czf dist/molt-$(VERSION).tar.gz molt-$(VERSION)
	@echo "dist/molt-$(VERSION).tar.gz"

# Debian's chromium for the viewer's browser tests (CI runs as root on a clean machine).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	  else echo "chromium missing and not root: browser tests will be skipped"; fi; }

run: install viewer
	@echo "molt viewer: http://$(LISTEN)/"
	$(MOLT) run --source synth:snooker --state-dir ./var --listen $(LISTEN)

# Tests run on every core (pytest-xdist), each file on one worker so that its module fixtures (rendered
# clips, tracked stills) are made once.
test: install viewer browser
	$(PY) -m ruff check .
	$(PY) -m pytest -q -n auto --dist loadfile
	$(MAKE) --no-print-directory test-nano

# The Nano's own stack: Python 3.8 with deploy/requirements-nano.txt (x86 wheels of the same
# pins), running the HTTP, store and daemon tests, the hostile-client ones among them (the
# Starlette/uvicorn/h11 releases there are not the ones above). Python 3.8 from PATH, else
# pyenv's newest 3.8 (NANO_PYTHON=/path/to/python3.8 to choose).
NANO_PYTHON ?= $(shell command -v python3.8 2>/dev/null || ls -d "$$(pyenv root 2>/dev/null)"/versions/3.8*/bin/python3.8 2>/dev/null | sort -V | tail -n 1)
NANO_VENV   ?= .venv-nano
NANO_PY     := $(NANO_VENV)/bin/python
NANO_STAMP  := $(NANO_VENV)/.installed
# Test tools for Python 3.8 (not in the lock: the box does not run tests).
NANO_TEST_PINS := pytest==8.3.5 pytest-xdist==3.6.1 httpx==0.28.1
NANO_TESTS  := tests/appliance/http/test_hostile.py tests/appliance/http/test_api.py tests/appliance/http/test_events.py \
               tests/appliance/http/test_admin.py tests/appliance/store/test_store.py tests/appliance/store/test_store_faults.py \
               tests/appliance/daemon/test_sdnotify.py tests/appliance/daemon/test_service.py

nano-venv: $(NANO_STAMP)

$(NANO_STAMP): deploy/requirements-nano.txt Makefile
	@test -n "$(NANO_PYTHON)" || { echo "make test-nano: no Python 3.8 (PATH or pyenv); set NANO_PYTHON=" >&2; exit 1; }
	$(NANO_PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 8), sys.version'
	test -x $(NANO_PY) || $(NANO_PYTHON) -m venv $(NANO_VENV)
	$(NANO_PY) -m pip install --quiet --upgrade 'pip<25'
	$(NANO_PY) -m pip install --quiet --only-binary=:all: -r deploy/requirements-nano.txt $(NANO_TEST_PINS)
	touch $(NANO_STAMP)

test-nano: nano-venv
	PYTHONPATH=$(CURDIR) $(NANO_PY) -m pytest -q -n auto --dist loadfile -p no:cacheprovider $(NANO_TESTS)

# The bench runs in its own venv: the OpenCV trackers the paper compared (MOSSE, MedianFlow,
# Boosting, TLD are in cv2.legacy of 4.10, not 5.x) need opencv-contrib-python-headless, whose cv2
# collides with the box's opencv-python-headless in one venv. So: molt with the bench extra (and
# the contrib pin), then the box's wheel removed and the contrib wheel reinstalled over the hole.
BENCH_VENV  ?= .venv-bench
BENCH_STAMP := $(BENCH_VENV)/.installed
CONTRIB_PIN := opencv-contrib-python-headless==4.10.0.84

bench-venv: $(BENCH_STAMP)

$(BENCH_STAMP): pyproject.toml
	test -x $(BENCH_VENV)/bin/python || $(PYTHON) -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(BENCH_VENV)/bin/python -m pip install --quiet -e '.[bench]' '$(CONTRIB_PIN)'
	$(BENCH_VENV)/bin/python -m pip uninstall --quiet -y opencv-python-headless
	$(BENCH_VENV)/bin/python -m pip install --quiet --force-reinstall --no-deps '$(CONTRIB_PIN)'
	$(BENCH_VENV)/bin/python -c "import cv2; assert hasattr(cv2, 'legacy'), 'cv2.legacy missing'; print('bench venv: OpenCV', cv2.__version__)"
	touch $(BENCH_STAMP)

# The whole peer table + speed + daemon figures in one run: bench-results/bench.json and the
# printed table in bench-results/bench.txt. The slow OpenCV trackers (CSRT, MIL, Boosting, TLD)
# run on a 30-frame window of each rendered clip (BENCH_ARGS="--slow-peer-frames 0" for whole
# clips: hours); about 20 minutes on one free core here.
bench: install viewer bench-venv
	$(BENCH_VENV)/bin/molt bench $(BENCH_ARGS)

clean:
	rm -rf $(VENV) .venv-bench $(NANO_VENV) viewer/node_modules appliance/static/vendor var bench-results
