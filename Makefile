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
# empty: each engine's own sliding-phase rate (dem_reference: Engine.comparison_protocol)
RATE_FACTOR ?=
OUT     ?= reports/compare
ENSEMBLE ?= 0
# DEM results are cached (by scene, protocol, inputs and code) here; make clean removes them
CACHE   ?= $(CURDIR)/.cache/dem
export DEM_CACHE ?= $(CACHE)
# OVERWRITE=1 lets compare write into a folder that already holds a report (docs/results/...)
OVERWRITE ?=

.PHONY: setup setup-cholmod test validate validate-paper compare paper-results figures verdicts sweep bench bench-dem-cost engines engines-all clean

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
	$(VPY) -m comparisons run --engine $(ENGINE) --L $(L) --mu $(MU) --kt $(KT) --alpha0 $(ALPHA0) --phig $(PHIG) --theta-end $(THETA_END) $(if $(RATE_FACTOR),--rate-factor $(RATE_FACTOR)) --ensemble $(ENSEMBLE) --cache $(CACHE) --out $(OUT) $(if $(OVERWRITE),--overwrite)

# The paper's own scenes (Figs. 3 and 4: L = 100, mu = 0.5 and 0.1) against the engines, into
# docs/results/ (Fig. 4's scene with the model's round-off ensemble for its chaotic late measures)
paper-results: $(STAMP) engines-all
	$(MAKE) compare L=100 MU=0.5 ENGINE=$(ENGINE) OUT=docs/results/compare_L100_mu0.5 OVERWRITE=1
	$(MAKE) compare L=100 MU=0.1 ENGINE=$(ENGINE) ENSEMBLE=4 OUT=docs/results/compare_L100_mu0.1 OVERWRITE=1

# by hand, not in CI: reruns the paper scenes (cached DEM runs are reused) and asserts that every
# row of every pair passes or fails with a measured reason (pytest marker `paper`)
validate-paper: $(STAMP) engines-all
	PAPER_CACHE=$(abspath $(CACHE)) $(VPY) -m pytest -q -m paper -o addopts=''

figures: $(STAMP)
	$(VPY) -m linmodel figures --out reports/figures

# the README's verdict table and docs/verdicts.png, from the committed reports
VERDICT_DIRS ?= $(sort $(patsubst %/,%,$(dir $(wildcard docs/results/compare_*/summary.json))))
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

# the engines' cost per unit theta against L (10, 30, 100), one at a time: CSV in benchmarks/results
bench-dem-cost: $(STAMP) engines-all
	$(VPY) benchmarks/bench_dem_cost.py --out benchmarks/results/dem_cost.csv

clean:
	rm -rf $(VENV) reports .cache
