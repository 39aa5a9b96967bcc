# Two commands for a fresh machine: `make demo` and `make test`.
# Both create .venv and install on first use; nothing needs installing by hand.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
export ANNY_CACHE_DIR ?= $(CURDIR)/.cache/anny

.PHONY: demo test install clean

install: $(STAMP)

# torch is installed first and pinned: a looser requirement pulls a multi-GB CUDA build.
# Open3D (the dense scene's TSDF fusion) loads libusb-1.0 from the system: Debian's package.
$(STAMP): pyproject.toml
	@ldconfig -p | grep -q libusb-1.0 || apt-get install -y -q libusb-1.0-0 > /dev/null 2>&1 \
		|| (apt-get update -q > /dev/null 2>&1 && apt-get install -y -q libusb-1.0-0 > /dev/null 2>&1) \
		|| echo "libusb-1.0 not installed: open3d will not import, and the scene stays the ground's height field"
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[test,smplx,viewer,batch]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/egomocap demo --out demo_out

# Debian's Chromium, for the test that opens report.html headless (skipped if apt is unavailable
# to a non-root user; CI runs as root and installs it).
CHROMIUM := $(shell command -v chromium 2>/dev/null)

# Two workers (pytest-xdist), one test file each at a time (a file's fixtures are built once):
# 502 s instead of 793 s on this 2-core machine (docs/decisions.md, *The suite's time*).
test: $(STAMP)
ifeq ($(CHROMIUM),)
	-(apt-get install -y -q chromium > /dev/null 2>&1 || (apt-get update -q > /dev/null 2>&1 && apt-get install -y -q chromium > /dev/null 2>&1)) || echo "chromium not installed: the report screenshot test will fail"
endif
	$(PY) -m pytest -q -n 2 --dist loadfile --durations=15

clean:
	rm -rf demo_out .pytest_cache
