# Two commands for a new user:  `make compare` (set up + main job) and `make test`.
PY      ?= python3
VENV    := .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
# Scene and run: only what is set here reaches the command; everything else is the CLI's own
# default (linmodel.Scene, linmodel.scene.RUN, the first registered engine). make compare L=100 MU=0.1
ENGINE  ?=
L       ?=
MU      ?=
KT      ?=
ALPHA0  ?=
PHIG    ?=
THETA_END ?=
# empty: each engine's own sliding-phase rate (dem_reference: Engine.comparison_protocol)
RATE_FACTOR ?=
OUT     ?=
# model runs with the contact lines turned at random (the model's uncertainty; empty: the default)
PERTURBED ?=
# seconds each engine may run in all (empty: no limit; the default limit is on a stall, and a
# stopped run keeps its checkpoint: the same make compare resumes it)
TIME_LIMIT ?=
# DEM results are cached (by scene, protocol, inputs and code) here; make clean removes them
CACHE   ?= $(CURDIR)/.cache/dem
export DEM_CACHE ?= $(CACHE)
# OVERWRITE=1 lets compare write into a folder that already holds a report (docs/results/...)
OVERWRITE ?=
# --NAME VALUE for each variable that is set
opt = $(if $(2),$(1) $(2))

.PHONY: setup setup-cholmod test test-without-numba test-latest upgrade validate validate-paper compare paper-results figures verdicts sweep bench bench-kernel bench-compare bench-dem-cost engines engines-all clean

# Every install takes the exact versions of the lock (pip's constraints, build backend included);
# only `make upgrade` moves them.
LOCK    := requirements-lock.txt
EXTRAS  ?= test,kernel
$(STAMP): pyproject.toml $(LOCK)
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet -c $(LOCK) --upgrade pip
	$(VPY) -m pip install --quiet -c $(LOCK) --build-constraint $(LOCK) -e '.[$(EXTRAS)]'
	touch $(STAMP)

setup: $(STAMP)

# optional: CHOLMOD for solver='cholmod' (Debian's SuiteSparse headers, then scikit-sparse 0.4)
setup-cholmod: $(STAMP)
	@dpkg -s libsuitesparse-dev >/dev/null 2>&1 || { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y libsuitesparse-dev; }
	$(VPY) -m pip install --quiet -c $(LOCK) --build-constraint $(LOCK) -e '.[$(EXTRAS),cholmod]'

# The DEM engines' Debian packages (each engine names its own in dem_reference), installed
# with apt-get only when missing (the machine runs as root). ENGINE=yade, liggghts or all.
engines: $(STAMP)
	$(VPY) -m dem_reference install $(call opt,--engine,$(ENGINE))

engines-all: $(STAMP)
	$(VPY) -m dem_reference install --engine all

# the linter, then the default suite (its slowest tests listed: the suite is kept under 10 minutes on 2 cores)
test: $(STAMP) engines-all
	$(VPY) -m ruff check .
	$(VPY) -m pytest -q --durations=15

# the suite as on a machine without the compiler: numba hidden from every Python process (the
# NumPy path runs; the kernel's own tests skip with the reason)
test-without-numba: $(STAMP) engines-all
	PYTHONPATH=$(CURDIR)/tools/without_numba $(VPY) -m pytest -q

validate: $(STAMP) engines-all
	$(VPY) -m pytest -q -m validate -o addopts=''

compare: $(STAMP) engines
	$(VPY) -m comparisons run $(call opt,--engine,$(ENGINE)) $(call opt,--L,$(L)) $(call opt,--mu,$(MU)) \
	  $(call opt,--kt,$(KT)) $(call opt,--alpha0,$(ALPHA0)) $(call opt,--phig,$(PHIG)) \
	  $(call opt,--theta-end,$(THETA_END)) $(call opt,--rate-factor,$(RATE_FACTOR)) \
	  $(call opt,--perturbed,$(PERTURBED)) $(call opt,--time-limit,$(TIME_LIMIT)) $(call opt,--dem-jobs,$(DEM_JOBS)) $(call opt,--out,$(OUT)) \
	  --cache $(CACHE) $(if $(OVERWRITE),--overwrite)

# The paper's own scenes (Figs. 3 and 4: L = 100, mu = 0.5 and 0.1) against the engines, and L = 100
# at mu = 0.3 and 1.0 against YADE, into docs/results/, each side with its uncertainty variants (comparisons.variants)
paper-results: $(STAMP) engines-all
	$(MAKE) compare L=100 MU=0.5 ENGINE=$(or $(ENGINE),all) OUT=docs/results/compare_L100_mu0.5 OVERWRITE=1
	$(MAKE) compare L=100 MU=0.1 ENGINE=$(or $(ENGINE),all) OUT=docs/results/compare_L100_mu0.1 OVERWRITE=1
	$(MAKE) compare L=100 MU=0.3 ENGINE=yade OUT=docs/results/compare_L100_mu0.3 OVERWRITE=1
	$(MAKE) compare L=100 MU=1.0 ENGINE=yade OUT=docs/results/compare_L100_mu1.0 OVERWRITE=1

# by hand, not in CI: reruns the paper scenes (cached DEM runs are reused) and asserts that every
# row of every pair is decided and every failing one is a named finding (pytest marker `paper`)
validate-paper: $(STAMP) engines-all
	PAPER_CACHE=$(abspath $(CACHE)) $(VPY) -m pytest -q -m paper -o addopts=''

figures: $(STAMP)
	$(VPY) -m linmodel figures --out reports/figures

# the README's verdict table and docs/verdicts.png, from the committed reports
VERDICT_DIRS ?= $(sort $(patsubst %/,%,$(dir $(wildcard docs/results/compare_*/summary.json docs/results/*/scenes/*/summary.json))))
verdicts: $(STAMP)
	$(VPY) -m comparisons verdicts $(VERDICT_DIRS) --out docs/verdicts.png --readme README.md

# a table of scenes on a local Dask cluster: make sweep TABLE=examples/sweep_mu.csv
TABLE ?= examples/sweep_mu.csv
SWEEP_OUT ?= reports/sweep
sweep: $(STAMP) engines-all
	$(VPY) -m comparisons sweep $(TABLE) --out $(SWEEP_OUT)

bench: $(STAMP) engines-all
	$(VPY) benchmarks/bench_model.py --out benchmarks/results
	$(VPY) benchmarks/bench_dem_rate.py --engine yade --L 30
	$(VPY) benchmarks/bench_dem_rate.py --engine liggghts --L 30
	$(VPY) benchmarks/bench_liggghts_noise.py --L 10

# the fast stepper's compiled kernel against its NumPy path, the direct loop and the code before it
# (paper scenes at L = 100, L = 300): bench_kernel.csv and bench_kernel_micro.csv, over an hour on 2 cores
bench-kernel: $(STAMP)
	OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 $(VPY) benchmarks/bench_kernel.py --parts scenes,big,micro --repeats 3

# the whole comparison from an empty cache with the model/DEM split (Fig. 4's scene by default, over
# two hours on 2 cores); BENCH_WORK keeps its cache, so that `make bench-compare RESUME=1` goes on
# with one stopped before its end
BENCH_L    = $(or $(L),100)
BENCH_MU   = $(or $(MU),0.1)
BENCH_WORK ?= .bench-compare-L$(BENCH_L)-mu$(BENCH_MU)
bench-compare: $(STAMP) engines-all
	OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 $(VPY) benchmarks/bench_compare.py --L $(BENCH_L) --mu $(BENCH_MU) --work $(BENCH_WORK) $(if $(RESUME),--resume,)

# the engines' cost per unit theta against L (10, 30, 100), one at a time: CSV in benchmarks/results
bench-dem-cost: $(STAMP) engines-all
	$(VPY) benchmarks/bench_dem_cost.py --out benchmarks/results/dem_cost.csv

# Drift: the suite with the newest versions the registry serves (not the lock), in a venv of its
# own; says which versions moved. By hand or scheduled, beside CI's locked run.
LATEST  := .venv-latest
test-latest: engines-all
	rm -rf $(LATEST)
	$(PY) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet -e '.[$(EXTRAS)]'
	$(LATEST)/bin/python -m pip freeze --exclude-editable > $(LATEST)/freeze.txt
	$(VPY) tools/lockfile.py diff $(LOCK) $(LATEST)/freeze.txt
	$(LATEST)/bin/python -m pytest -q -p no:cacheprovider

# Refresh the lock: the newest versions must pass the suite and leave the deterministic part of
# the paper-scene regression (tools/regression.py) where it was; then they become the lock.
upgrade: test-latest
	$(LATEST)/bin/python tools/regression.py --check
	$(VPY) tools/lockfile.py write $(LOCK) $(LATEST)/freeze.txt
	rm -f $(STAMP)

clean:
	rm -rf $(VENV) $(LATEST) reports .cache
