# Two commands for a new user:  `make compare` (set up + main job) and `make test`.
PY      ?= python3
VENV    := .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
ENGINE  ?= yade
L       ?= 30
MU      ?= 0.5
KT      ?= 0.1
ALPHA0  ?= 60
PHIG    ?= -15
THETA_END ?= 20
RATE_FACTOR ?= 0.25
OUT     ?= reports/compare
# DEM results are cached (by scene, protocol, inputs and code) here; make clean removes them
export DEM_CACHE ?= $(CURDIR)/.cache/dem

.PHONY: setup setup-cholmod test validate compare figures verdicts sweep bench engines engines-all clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# optional: CHOLMOD for solver='cholmod' (Debian's SuiteSparse headers, then scikit-sparse 0.4)
setup-cholmod: $(STAMP)
	@dpkg -s libsuitesparse-dev >/dev/null 2>&1 || { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y libsuitesparse-dev; }
	$(VPY) -m pip install --quiet -e '.[test,cholmod]'

# The DEM engines' Debian packages (each engine names its own in dem_reference), installed
# with apt-get only when missing (the machine runs as root). ENGINE=yade, liggghts or all.
engines: $(STAMP)
	$(VPY) -m dem_reference install --engine $(ENGINE)

engines-all: $(STAMP)
	$(VPY) -m dem_reference install --engine all

test: $(STAMP) engines-all
	$(VPY) -m pytest -q

validate: $(STAMP) engines-all
	$(VPY) -m pytest -q -m validate -o addopts=''

compare: $(STAMP) engines
	$(VPY) -m comparisons run --engine $(ENGINE) --L $(L) --mu $(MU) --kt $(KT) --alpha0 $(ALPHA0) --phig $(PHIG) --theta-end $(THETA_END) --rate-factor $(RATE_FACTOR) --out $(OUT)

figures: $(STAMP)
	$(VPY) -m linmodel figures --out reports/figures

# the README's verdict table and docs/verdicts.png, from the committed reports
VERDICT_DIRS ?= $(sort $(wildcard docs/results/compare_*))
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

clean:
	rm -rf $(VENV) reports .cache
