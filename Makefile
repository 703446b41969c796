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

.PHONY: setup setup-cholmod test validate compare figures bench engines engine-yade engine-liggghts clean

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

# Debian packages for the DEM engines, installed only when missing (the machine runs as root).
engine-yade:
	@command -v yade >/dev/null 2>&1 || { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y yade; }

engine-liggghts:
	@{ command -v liggghts >/dev/null 2>&1 && command -v mpirun >/dev/null 2>&1; } || { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y liggghts openmpi-bin; }

ENGINE_DEPS := $(if $(filter yade,$(ENGINE)),engine-yade,$(if $(filter liggghts,$(ENGINE)),engine-liggghts,engine-yade engine-liggghts))
engines: $(ENGINE_DEPS)

test: $(STAMP) engine-yade engine-liggghts
	$(VPY) -m pytest -q

validate: $(STAMP) engine-yade engine-liggghts
	$(VPY) -m pytest -q -m validate -o addopts=''

compare: $(STAMP) engines
	$(VPY) -m comparisons run --engine $(ENGINE) --L $(L) --mu $(MU) --kt $(KT) --alpha0 $(ALPHA0) --phig $(PHIG) --theta-end $(THETA_END) --rate-factor $(RATE_FACTOR) --out reports/compare

figures: $(STAMP)
	$(VPY) -m linmodel figures --out reports/figures

bench: $(STAMP) engine-yade engine-liggghts
	$(VPY) benchmarks/bench_model.py --out benchmarks/results
	$(VPY) benchmarks/bench_yade_rate.py --L 30
	$(VPY) benchmarks/bench_liggghts_rate.py --L 30
	$(VPY) benchmarks/bench_liggghts_noise.py --L 10

clean:
	rm -rf $(VENV) reports .cache
