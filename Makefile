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

demo: $(STAMP)
	@mkdir -p runs/demo
	$(BIN)/sojourn launch launch/demo.yaml --for 10
	$(BIN)/sojourn info runs/demo/demo.mcap
	@echo "recording: runs/demo/demo.mcap (open it in Foxglove, or: sojourn replay runs/demo/demo.mcap)"

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python bench/bus.py

schemas: $(STAMP)
	$(BIN)/sojourn schemas export

clean:
	rm -rf $(VENV) runs build *.egg-info
