# equitissue: set-up, main job, tests. Every target is idempotent.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.equitissue-installed
SYSPKG := libsuitesparse-dev libopenblas0-pthread

.PHONY: setup demo test test-slow lint derive clean

setup: $(STAMP)

# System libraries (root + apt only), the virtual environment, the package with its extras.
$(STAMP): pyproject.toml
	@set -e; \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  need=""; \
	  for p in $(SYSPKG); do dpkg -s $$p >/dev/null 2>&1 || need="$$need $$p"; done; \
	  python3 -c 'import ensurepip' 2>/dev/null || need="$$need python3-venv"; \
	  python3 -c 'import os, sysconfig; assert os.path.exists(sysconfig.get_paths()["include"] + "/Python.h")' 2>/dev/null || need="$$need python3-dev"; \
	  command -v gcc >/dev/null 2>&1 || need="$$need gcc"; \
	  if [ -n "$$need" ]; then \
	    echo "equitissue: installing system packages:$$need"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$need >/dev/null; \
	  fi; \
	fi; \
	[ -x $(PY) ] || python3 -m venv $(VENV); \
	$(PY) -m pip install -q --upgrade pip; \
	$(PY) -m pip install -q -e ".[plot,sweep,io,test]"; \
	if [ -e /usr/include/suitesparse/cholmod.h ]; then \
	  $(PY) -m pip install -q -e ".[cholmod]" || echo "equitissue: scikit-sparse failed to build: CHOLMOD unavailable, using pyamg/SuperLU"; \
	else \
	  echo "equitissue: SuiteSparse not installed (needs root and apt): CHOLMOD unavailable, using pyamg/SuperLU"; \
	fi; \
	touch $(STAMP)

demo: setup
	$(PY) studies/demo.py

test: setup
	$(PY) -m ruff check equitissue derivations tests studies
	$(PY) -m pytest -q -n 2 --dist loadfile  # two workers, one per core; a file's tests share a worker

test-slow: setup
	$(PY) -m pytest -q -m "slow or stress" -n 2 --dist worksteal  # six long tests, balanced over two workers

derive: setup
	$(PY) -m derivations

clean:
	rm -rf $(VENV) results .pytest_cache .ruff_cache
