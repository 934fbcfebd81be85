# jaxmps: `make run` runs the default case, `make test` runs the test suite.
# Both create .venv at the repository root when it is missing (Python >= 3.12 is required:
# jax >= 0.11 needs it, and older jax silently miscomputes on CPU under jit).
VENV := .venv
PY := $(VENV)/bin/python
CASE ?= faraday-validation-probe-2d
OUT ?= results/$(CASE)
# test workers (pytest-xdist): one per core, at most 4 (each holds its own JAX); JOBS=0 runs serially
JOBS ?= auto
XDIST = -n $(JOBS) --maxprocesses=4 --dist worksteal

.PHONY: run test test-slow bench venv clean

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	@PYBIN="$$(sh tools/find-python.sh)" || exit 1; \
	  if [ ! -x $(PY) ]; then echo "creating $(VENV) with $$PYBIN"; "$$PYBIN" -m venv $(VENV); fi
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $@

run: venv
	$(VENV)/bin/jaxmps run $(CASE) -o $(OUT)

test: venv
	$(PY) -m pytest -q $(XDIST) --durations=20 tests notebooks --nbmake

test-slow: venv
	$(PY) -m pytest -q $(XDIST) -m slow

bench: venv
	$(PY) benchmarks/step_cost.py

clean:
	rm -rf $(VENV) results
