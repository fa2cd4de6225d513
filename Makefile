# The newcomer's path: `make run` and `make test` on a fresh clone, with only
# Python >= 3.11 and pip.  Both create .venv and install the project first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: run test lint lock bench clean

# Everything is installed at the versions of lock.txt.  Builds stay isolated: scikit-fmm comes as an
# sdist on some indexes and builds with meson-python, which the venv does not hold.
LOCK := -c lock.txt

$(BIN)/.installed: pyproject.toml setup.py lock.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet $(LOCK) pip setuptools wheel
	$(BIN)/python -m pip install --quiet $(LOCK) -e '.[dev]'
	touch $@

# MAVProxy, the real ground station of the interoperability tests, headless:
# --no-deps skips its GUI stack (wxPython, matplotlib, opencv: ~600 MB).
MAVPROXY := mavproxy pymavlink pyserial lxml fastcrc
$(BIN)/.mavproxy: $(BIN)/.installed
	$(BIN)/python -m pip install --quiet $(LOCK) --no-deps $(MAVPROXY)
	touch $@

# Re-resolve every dependency in a scratch venv and freeze it into lock.txt (then run `make test`).
lock:
	rm -rf .lock-venv
	$(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip setuptools wheel
	.lock-venv/bin/python -m pip install --quiet -e '.[dev,bench]'
	.lock-venv/bin/python -m pip install --quiet --no-deps $(MAVPROXY)
	{ grep '^#' lock.txt; .lock-venv/bin/pip freeze --all --exclude-editable | sort -f; } > lock.txt.new
	mv lock.txt.new lock.txt
	rm -rf .lock-venv

# The main job: the paper's mission with three emulated vehicles (builds the
# tables on the first run), leaving summary.json, an MCAP per vehicle and
# tracks.png under runs/.
run: $(BIN)/.installed
	$(BIN)/rasauv sim

# The lock first: an unpinned package is how a fresh clone went red before any test ran.
lint: $(BIN)/.installed
	$(BIN)/python .ci/check_lock.py
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# Two workers for the two cores of CI (pytest-xdist); the wall-clock tests share one (tests/conftest.py).
# The 20 slowest tests are listed at the end: the suite must stay under 10 minutes on 2 cores.
# The tables are built first, once: a daemon started by a test on a fresh clone would otherwise build
# them itself (a minute) while the test waits for it to be ready.
test: lint $(BIN)/.mavproxy
	$(BIN)/rasauv tables verify tables/remus100 || $(BIN)/rasauv tables build
	$(BIN)/pytest -q -n 2 --dist loadgroup --durations=20

bench: $(BIN)/.installed
	$(BIN)/rasauv bench model

clean:
	rm -rf $(VENV) .lock-venv .pytest_cache .mypy_cache .ruff_cache *.egg-info
