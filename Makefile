# The verbs people type. `make run` and `make test` install what they need first.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
MOLT   := $(VENV)/bin/molt
STAMP  := $(VENV)/.installed
VIEWER_STAMP := appliance/static/vendor/.installed
LISTEN ?= 127.0.0.1:8080

.PHONY: install viewer browser run test bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The phone viewer's X3D browser comes from the npm registry and is served by the box itself.
viewer: $(VIEWER_STAMP)

$(VIEWER_STAMP): viewer/package.json
	cd viewer && npm install --no-audit --no-fund --loglevel=error
	rm -rf appliance/static/vendor && mkdir -p appliance/static/vendor
	cp -r viewer/node_modules/x_ite/dist appliance/static/vendor/x_ite
	touch $(VIEWER_STAMP)

# Debian's chromium for the viewer's browser tests (CI runs as root on a clean machine).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	  else echo "chromium missing and not root: browser tests will be skipped"; fi; }

run: install viewer
	@echo "molt viewer: http://$(LISTEN)/"
	$(MOLT) run --source synth:snooker --state-dir ./var --listen $(LISTEN)

test: install viewer browser
	$(PY) -m pytest -q

bench: install viewer
	$(MOLT) bench

clean:
	rm -rf $(VENV) viewer/node_modules appliance/static/vendor var
