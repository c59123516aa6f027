# One command per job; each prepares what it needs first.
#   make demo   the main job on the simulator (creates .venv and installs on first use)
#   make test   the test suite (also checks the services the tests need)
# `make help` lists every target.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# Written after a successful install: the venv is rebuilt only when pyproject.toml is newer.
STAMP  := $(VENV)/.installed
# Debian installs mosquitto in /usr/sbin, which a non-root PATH often lacks.
export PATH := $(PATH):/usr/sbin

BENCHES := $(filter-out bench/_bench.py,$(sort $(wildcard bench/*.py)))

.DEFAULT_GOAL := help
.PHONY: help demo test lint bench services clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | \
		awk 'BEGIN {FS = ":.*## "} {printf "  make %-9s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else \
		"khepera-maps needs Python >= 3.11; this is " + sys.version.split()[0] + \
		" (make PYTHON=python3.11 ...)")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -e '.[dev,sb3,sweep]'
	@touch $@

demo: $(STAMP) ## run the demo on the simulator; writes ./report/ (about 2 minutes)
	$(BIN)/khepera demo

test: $(STAMP) services ## run the test suite, slow end-to-end tests included (about 12 minutes)
	$(BIN)/pytest -rs

lint: $(STAMP) ## ruff and mypy (strict)
	$(BIN)/ruff check .
	$(BIN)/mypy

bench: $(STAMP) ## every benchmark in bench/, one after another (numbers for bench/RESULTS.md)
	@for b in $(BENCHES); do \
		echo "## $$b"; \
		$(BIN)/python $$b || exit $$?; \
		echo; \
	done

# $(call need,COMMAND,DEBIAN-PACKAGE,WHY): root on Debian gets the package installed; anyone
# else is told how.
need = command -v $(1) >/dev/null 2>&1 || { \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing $(2) ($(3))"; \
		apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(2) >/dev/null; \
	else \
		echo "make test needs $(1) ($(3)):" >&2; \
		echo "  sudo apt-get install $(2)   (Debian/Ubuntu)" >&2; \
		exit 1; \
	fi; }

# The MQTT tests start a real Mosquitto broker on a free port, and the live view's tests drive
# Debian's headless Chromium (Playwright, never a downloaded browser). Root on Debian gets both
# installed; anyone else is told how.
services:
	@$(call need,mosquitto,mosquitto,the MQTT tests start a broker on a free port)
	@command -v openssl >/dev/null 2>&1 || { \
		echo "make test needs openssl for the TLS telemetry test: sudo apt-get install openssl" >&2; \
		exit 1; }
	@$(call need,chromium,chromium,the live view's tests drive a headless browser; none is downloaded)

clean: ## remove the virtual environment, the demo's report and caches
	rm -rf $(VENV) report .pytest_cache .mypy_cache .ruff_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
