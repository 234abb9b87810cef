# Two commands for a fresh machine: `make demo` and `make test`.
VENV    ?= .venv
PY      := $(VENV)/bin/python
MPIRUN  := $(VENV)/bin/mpirun
STAMP   := $(VENV)/.installed

.PHONY: demo test test-serial test-mpi lint bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || { P=$$(tools/find_python.sh) && echo "creating $(VENV) with $$P" && $$P -m venv $(VENV); }
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dolfinx,dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/hybrid-fx run demos/sphere_on_plate.toml

test: $(STAMP)
	$(MAKE) test-serial test-mpi

test-serial: $(STAMP)
	$(PY) -m pytest -q tests

# The same suite on two ranks; tests marked `serial` spawn their own MPI jobs and are skipped.
test-mpi: $(STAMP)
	$(MPIRUN) -n 2 $(PY) -m pytest -q -m "not serial" -p no:cacheprovider tests

lint: $(STAMP)
	$(VENV)/bin/ruff check hybrid_fx geometry solvers tests demos benchmarks
	$(VENV)/bin/mypy hybrid_fx geometry solvers

bench: $(STAMP)
	$(VENV)/bin/hybrid-fx bench

clean:
	rm -rf $(VENV) out
