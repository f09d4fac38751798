# Thin front end over the granbench CLI. `make demo` and `make test` are the two
# set-up commands of the README: both create .venv and install the package first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
BIN    := $(VENV)/bin
GB     := $(BIN)/granbench
JOBS   ?= 2
LOCK   := requirements.lock

.PHONY: install test test-all validation demo report bodies paper bench status clean-venv example-external calibrate column-family lock venv-latest test-latest

# The default environment is the lock file: exact versions with their SHA-256 hashes (pip refuses
# anything else), every dependency pinned (--no-deps), the package itself installed editable against
# the locked setuptools (--no-build-isolation: no unpinned build environment). CI uses it too.
$(BIN)/.installed: pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --no-deps --require-hashes -r $(LOCK)
	$(BIN)/python -m pip install --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	touch $@

install: $(BIN)/.installed

# The newest versions pyproject.toml allows, in a venv of their own (.venv-latest): `make test-latest`
# runs the default tier with them.
venv-latest: .venv-latest/bin/.installed
.venv-latest/bin/.installed: pyproject.toml
	$(PYTHON) -m venv .venv-latest
	# the build tools too (pyproject's [build-system]): the venv's bundled setuptools 65 without wheel
	# failed the wheel test, which builds without isolation
	.venv-latest/bin/python -m pip install --upgrade pip "setuptools>=68" wheel
	.venv-latest/bin/python -m pip install --upgrade -e ".[test,dist]"
	touch $@

test-latest: venv-latest
	.venv-latest/bin/python -m pip list --format=freeze | grep -iE '^(numpy|numba|llvmlite|taichi|scipy|h5py)=='
	.venv-latest/bin/python -m pytest -q

# Refresh the lock from pyproject.toml's ranges (pip-tools in a throw-away venv; needs the network):
# the newest versions that satisfy them today, with hashes; review the diff, run make test, commit.
lock:
	rm -rf .venv-lock && $(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python -m pip install --quiet "pip-tools>=7.4"
	.venv-lock/bin/pip-compile --quiet --generate-hashes --allow-unsafe --strip-extras --all-build-deps \
	  --extra test --extra dist --no-emit-index-url --no-emit-find-links --upgrade -o $(LOCK) pyproject.toml
	rm -rf .venv-lock

# Default tier: unit + verification + regression (under 15 min on 2 cores).
test: install
	$(BIN)/python -m pytest -q

# Full-size validation runs (opt-in, long).
validation: install
	$(BIN)/python -m pytest -q -s -m validation tests/validation

# The main job: the small chute cases with both solvers (and the calibrated μ(I) MPM beside the
# Mohr-Coulomb one), then their report.
demo: install
	$(GB) report chute_30:small chute_40:small --solver both --mpm-variant small_mu_i -j $(JOBS) --out reports/

# the demo's reports and the impact block's beside them (one command for all three would be refused:
# it would replace the demo's chute reports, which show the μ(I) MPM too, with ones that do not)
report: demo
	$(GB) report impact_block:small --solver both -j $(JOBS) --out reports/

# The seed's classic DEM systems (bouncing pair, rotating drum with DEM and MPM, bladed mixer), in a
# folder of their own so that the chute index is left alone (about a minute).
bodies: install
	$(GB) report drum:small mixer:small sphere_pair --solver both -j $(JOBS) --out reports/bodies/

# Full-size reconstructed cases of the paper (long: see README).
paper: install
	$(GB) report chute_30 chute_40 --solver both --mpm-variant mu_i --seeds 5 -j $(JOBS) --out reports/

bench: install
	$(GB) bench dem-bed --n 20000 --threads 2 --repeat 3
	$(GB) bench dem-bed --n 20000 --threads 2 --repeat 3 --busy 1
	$(GB) bench dem-chute --threads 2 --repeat 2
	$(GB) bench mpm-collapse --particles 40000 --dim 2 --threads 2 --repeat 3

status: install
	$(GB) status

# μ(I) parameters of the chute_40 grains from steady DEM inclined flows: the calibration behind the
# library's [variants.mu_i] / [variants.small_mu_i] (7 cached runs of 16 s, ≈ 15–25 min on 2 cores);
# the report goes to reports/calibration/chute_40. Add --write to rewrite the variants in
# cases/library/chute_40.toml (chute_30 has the same grains: `granbench calibrate chute_30 … --write`
# reuses the same runs).
CALIBRATION = --angles 21,23,25,27,29,31,33 --end-time 16
calibrate: install
	$(GB) calibrate chute_40 $(CALIBRATION) -j $(JOBS)

# The example file of README "Importing another code's results": our own chute_40:small DEM result
# (run if missing, ~1 min) exported in the import format, then imported back as external:granbench-dem
# (forces only: its snapshots would be ~3 MB); `granbench baseline check chute_40:small --external
# granbench-dem --solver dem` then shows every measure on the DEM baseline's nominal value.
EXAMPLE_EXTERNAL := examples/external/chute_40_small_granbench_dem.csv
example-external: install
	$(GB) run chute_40:small --solver dem
	$(GB) export --case chute_40:small --solver dem --csv $(EXAMPLE_EXTERNAL) --who "granbench (make example-external)"
	$(GB) import $(EXAMPLE_EXTERNAL) --name granbench-dem --force

# The column-collapse family (issue 15): column_slot at a = H0/L0 = 8, 4, 2, 1, 0.5 with both solvers, then
# the family page (runout and final height against a, power-law fits) in reports/column_slot/.
column-family: install
	$(GB) sweep column_slot --grid geometry.sample_height_m=0.6,0.3,0.15,0.075,0.0375 --solver both \
	  -j $(JOBS) --family column --out reports/column_slot

clean-venv:
	rm -rf $(VENV) .venv-latest
