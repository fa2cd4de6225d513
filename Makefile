# The newcomer's path: `make run` and `make test` on a fresh clone, with only
# Python >= 3.11 and pip.  Both create .venv and install the project first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: run test lint bench clean

$(BIN)/.installed: pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

# MAVProxy, the real ground station of the interoperability tests, headless:
# --no-deps skips its GUI stack (wxPython, matplotlib, opencv: ~600 MB).
$(BIN)/.mavproxy: $(BIN)/.installed
	$(BIN)/python -m pip install --quiet --no-deps mavproxy pymavlink pyserial lxml fastcrc
	touch $@

# The main job: the paper's mission with three emulated vehicles (builds the
# tables on the first run), leaving summary.json, an MCAP per vehicle and
# tracks.png under runs/.
run: $(BIN)/.installed
	$(BIN)/rasauv sim

lint: $(BIN)/.installed
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# Two workers for the two cores of CI (pytest-xdist); the wall-clock tests share one (tests/conftest.py).
# The tables are built first, once: a daemon started by a test on a fresh clone would otherwise build
# them itself (a minute) while the test waits for it to be ready.
test: lint $(BIN)/.mavproxy
	$(BIN)/rasauv tables verify tables/remus100 || $(BIN)/rasauv tables build
	$(BIN)/pytest -q -n 2 --dist loadgroup

bench: $(BIN)/.installed
	$(BIN)/rasauv bench model

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache *.egg-info
