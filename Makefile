# `make demo` and `make test` work from a bare checkout: they create .venv, install sojourn
# with its dependencies and the Debian packages it needs, then run. A second run with nothing
# to install costs seconds (the stamp below is newer than pyproject.toml).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEBS   := libusb-1.0-0 libgl1

.PHONY: demo test bench schemas clean

$(STAMP): pyproject.toml scripts/ensure-debs
	@scripts/ensure-debs $(DEBS)
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
		{ echo "error: sojourn needs Python >= 3.11 ($(PYTHON) is $$($(PYTHON) --version))"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test]'
	@touch $(STAMP)

# The figure-eight through the rock field with every sensor on, in the fast profile (4x the
# thesis's speed and turn rate, physics unpaced, cameras at 1 Hz): a few minutes here. The full
# profile is `sojourn launch launch/record_figure8.yaml`.
demo: $(STAMP)
	@mkdir -p runs/demo
	@echo "demo: driving the figure-eight (fast profile: 0.2 m/s, cameras at 1 Hz); the follower ends the run"
	$(BIN)/sojourn launch launch/record_figure8.yaml --for 600 --arg rtf=0 --arg speed=0.2 \
		--arg max_turn=0.2 --arg camera_hz=1 --arg out=runs/demo/figure8.mcap
	$(BIN)/sojourn info runs/demo/figure8.mcap
	$(BIN)/python -m sojourn.plugins.mars_world.plot runs/demo/figure8.mcap -o runs/demo/figure8.png
	@echo "results: runs/demo/figure8.mcap (open it in Foxglove, or sojourn replay it) and runs/demo/figure8.png"

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python bench/bus.py

schemas: $(STAMP)
	$(BIN)/sojourn schemas export

clean:
	rm -rf $(VENV) runs build *.egg-info
