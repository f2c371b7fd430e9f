# rooftops — set-up and the two main commands.
#   make demo   set up (system library, .venv, packages) and run the main job: the
#               synthetic preset suite from rendered images to results/summary/accuracy.html
#   make test   set up and run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup system-deps demo test lint dry-run bench clean

setup: system-deps $(STAMP)

# Open3D needs libusb-1.0; install it with apt when we are root, else say what to install.
system-deps:
	@if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then :; \
	elif [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null; then \
	  echo "installing libusb-1.0-0 (needed by open3d)"; \
	  (apt-get install -y -q libusb-1.0-0 >/dev/null 2>&1 || (apt-get update -q >/dev/null && apt-get install -y -q libusb-1.0-0 >/dev/null)); \
	else \
	  echo "error: open3d needs the system library libusb-1.0-0; install it with: sudo apt-get install libusb-1.0-0" >&2; exit 1; \
	fi

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev,bench]'
	@touch $(STAMP)

demo: setup
	$(BIN)/snakemake --cores 2 --printshellcmds
	@echo "report: results/summary/accuracy.html (and accuracy.md); per dataset results/<name>/ (roofs.json, roofs.city.json, roofs.geojson, roofs.png, evaluation.md, reconstruct/reconstruction.md); logs in logs/"

test: setup
	$(BIN)/python scripts/make_config.py --check
	$(BIN)/python -m pytest -q
	$(BIN)/snakemake --lint
	$(BIN)/snakemake --cores 2 --dry-run --quiet rules

bench: setup
	$(BIN)/python benchmarks/segment_speed.py

clean:
	rm -rf results resources logs .snakemake
