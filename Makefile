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

.PHONY: setup test validate compare figures bench engines clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# Debian packages for the DEM engines, installed only when missing (the machine runs as root).
engines:
	@command -v yade >/dev/null 2>&1 || { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y yade; }
	@if [ "$(ENGINE)" != "yade" ]; then command -v liggghts >/dev/null 2>&1 || { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y liggghts openmpi-bin; }; fi

test: $(STAMP) engines
	$(VPY) -m pytest -q

validate: $(STAMP) engines
	$(VPY) -m pytest -q -m validate -o addopts=''

compare: $(STAMP) engines
	$(VPY) -m comparisons run --engine $(ENGINE) --L $(L) --mu $(MU) --kt $(KT) --alpha0 $(ALPHA0) --phig $(PHIG) --theta-end $(THETA_END) --out reports/compare

figures: $(STAMP)
	$(VPY) -m linmodel figures --out reports/figures

bench: $(STAMP)
	$(VPY) benchmarks/bench_model.py --out benchmarks/results

clean:
	rm -rf $(VENV) reports .cache
