# One command each: `make demo` (the main job) and `make test` (the tests).
# Both create .venv when it is missing and install the project (and OpenFOAM, where apt-get is usable).
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
THREADS ?= 2

.PHONY: demo test validate bench openfoam clean

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

# OpenFOAM v1912 from Debian for the tests that run interFoam; skipped tests say why when it is absent.
openfoam:
	@if command -v interFoam >/dev/null 2>&1; then \
	  echo "OpenFOAM: $$(command -v interFoam)"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "OpenFOAM: installing Debian's openfoam package"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openfoam >/dev/null; \
	else \
	  echo "OpenFOAM is missing: install it with 'sudo apt-get install -y openfoam' (Debian 12 gives v1912)."; \
	  echo "The tests that need interFoam will be skipped."; \
	fi

demo: $(STAMP) openfoam
	NUMBA_NUM_THREADS=$(THREADS) $(VENV)/bin/dambreak demo

test: $(STAMP) openfoam
	NUMBA_NUM_THREADS=$(THREADS) $(PY) -m pytest -q

# Long validation runs, skipped by `make test`.
validate: $(STAMP) openfoam
	NUMBA_NUM_THREADS=$(THREADS) $(PY) -m pytest -q -m slow

bench: $(STAMP)
	$(PY) -m sph.bench --out reports/bench/sph.json

clean:
	rm -rf runs .pytest_cache
