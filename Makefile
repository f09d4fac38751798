# Thin front end over the granbench CLI. `make demo` and `make test` are the two
# set-up commands of the README: both create .venv and install the package first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
BIN    := $(VENV)/bin
GB     := $(BIN)/granbench
JOBS   ?= 2

.PHONY: install test test-all validation demo report bodies paper bench status clean-venv example-external

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip >/dev/null
	$(BIN)/python -m pip install -e ".[test,dist]"
	touch $@

install: $(BIN)/.installed

# Default tier: unit + verification + regression (under 15 min on 2 cores).
test: install
	$(BIN)/python -m pytest -q

# Full-size validation runs (opt-in, long).
validation: install
	$(BIN)/python -m pytest -q -s -m validation tests/validation

# The main job: the small chute cases with both solvers, then their report.
demo: install
	$(GB) report chute_30:small chute_40:small --solver both -j $(JOBS) --out reports/

report: install
	$(GB) report chute_30:small chute_40:small impact_block:small --solver both -j $(JOBS) --out reports/

# The seed's classic DEM systems (bouncing pair, rotating drum with DEM and MPM, bladed mixer), in a
# folder of their own so that the chute index is left alone (about a minute).
bodies: install
	$(GB) report drum:small mixer:small sphere_pair --solver both -j $(JOBS) --out reports/bodies/

# Full-size reconstructed cases of the paper (long: see README).
paper: install
	$(GB) report chute_30 chute_40 --solver both -j $(JOBS) --out reports/

bench: install
	$(GB) bench dem-bed --n 20000 --threads 2 --repeat 3
	$(GB) bench dem-bed --n 20000 --threads 2 --repeat 3 --busy 1
	$(GB) bench dem-chute --threads 2 --repeat 2
	$(GB) bench mpm-collapse --particles 40000 --dim 2 --threads 2 --repeat 3

status: install
	$(GB) status

# The example file of README "Importing another code's results": our own chute_40:small DEM result
# (run if missing, ~1 min) exported in the import format, then imported back as external:granbench-dem
# (forces only: its snapshots would be ~3 MB); `granbench baseline check chute_40:small --external
# granbench-dem --solver dem` then shows every measure on the DEM baseline's nominal value.
EXAMPLE_EXTERNAL := examples/external/chute_40_small_granbench_dem.csv
example-external: install
	$(GB) run chute_40:small --solver dem
	$(GB) export --case chute_40:small --solver dem --csv $(EXAMPLE_EXTERNAL) --who "granbench (make example-external)"
	$(GB) import $(EXAMPLE_EXTERNAL) --name granbench-dem --force

clean-venv:
	rm -rf $(VENV)
