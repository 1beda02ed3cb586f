# coincide: the two commands of the README's quick start, and the checks CI runs.
#
#   make run    the main job: a full simulated initialization (half-steps, the physical
#               sensor on the wgpu renderer, lavapipe without a GPU) on the default robot,
#               sensor and target (installs missing Debian packages first)
#   make test   every check: formatting, clippy with warnings denied, the tests, a
#               one-shot smoke run of every criterion bench, and the library built
#               without its optional features
#
# Both install the Debian packages coincide needs where they are missing
# (scripts/setup-system.sh: HDF5, libudev, Mesa's Vulkan driver).

CARGO ?= cargo
export XDG_RUNTIME_DIR ?= /tmp

.PHONY: run test setup fmt clippy unit bench

run: setup
	$(CARGO) run --quiet --bin coincide -- init --rig sim

test: setup fmt clippy unit features

setup:
	@bash scripts/setup-system.sh

fmt:
	$(CARGO) fmt --all -- --check

clippy:
	$(CARGO) clippy --workspace --all-targets --quiet -- -D warnings

# --all-targets also builds the criterion benches and runs each once (criterion's test mode).
unit:
	$(CARGO) test --workspace --all-targets
	$(CARGO) test --workspace --doc

# The library without its heavy parts: coincide-run with no HDF5, serial line or wgpu
# (its features hdf5, live and gpu off), and the renderer's CPU backends alone.
.PHONY: features
features:
	$(CARGO) build --quiet -p coincide-run --no-default-features
	$(CARGO) test --quiet -p coincide-render --no-default-features

# Full benchmark runs (numbers for the README).
bench:
	$(CARGO) bench -p coincide-benches

# The Python package (python/, the module crates/coincide-py): a virtual environment
# .venv/ at the repository root (ignored by git) with maturin, pytest, numpy and pandas
# from PyPI, the package built into it by `maturin develop` (the dev profile, sharing
# target/ with cargo), and its tests under pytest. `make python` stops after the build.
VENV ?= .venv
PYTHON ?= python3
.PHONY: python test-python
python: setup
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check "maturin>=1.9,<2" patchelf "pytest>=7" "numpy>=1.21" "pandas>=1.3" h5py
	cd python && VIRTUAL_ENV=$(CURDIR)/$(VENV) PATH=$(CURDIR)/$(VENV)/bin:$$PATH $(CURDIR)/$(VENV)/bin/maturin develop --quiet
# The tests compare the package with the `coincide` binary of the same sources.
test-python: python
	$(CARGO) build --quiet --workspace --bins
	$(VENV)/bin/python -m pytest python/tests -q

# The Slurm study scripts end to end on a throwaway single-node cluster on this
# machine (installs munge and Slurm where missing; needs root): a 4-task array job
# of scripts/slurm/study.sbatch, merged, must equal the unsharded run.
.PHONY: test-slurm
test-slurm: setup
	$(CARGO) build --quiet --bin coincide
	bash scripts/slurm/test-slurm.sh

# The pages of `coincide view` in a real browser: Debian's chromium, headless, driven by
# playwright-core (tests/browser; no browser download). Every fixture, a diverged replay
# and three small studies: rendered without console errors, the path, the arm and the
# series drawn, the slider moving the arm; a 100,000-row recording's page within 10 MB and
# drawn within 5 s; pages and SVGs of injected names running none of their script;
# screenshots in target/browser-test/screenshots.
# Installs chromium and playwright-core first (scripts/setup-browser.sh).
.PHONY: test-browser screenshots
test-browser: setup
	bash scripts/setup-browser.sh
	$(CARGO) build --quiet --bin coincide
	node tests/browser/view.test.mjs

# The same, also writing the README's screenshots to docs/view/.
screenshots: setup
	bash scripts/setup-browser.sh
	$(CARGO) build --quiet --bin coincide
	SCREENSHOTS_TO=docs/view node tests/browser/view.test.mjs

# The fuzz targets (fuzz/, cargo fuzz on the stable compiler): every kept input and
# 20,000 new ones per target. `scripts/fuzz.sh campaign` runs the long campaigns.
.PHONY: fuzz-smoke
fuzz-smoke: setup
	bash scripts/fuzz.sh smoke
