# The README's commands. Each one installs what it needs first, so a fresh clone needs nothing else.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

CHROMIUM := /usr/bin/chromium

.PHONY: install demo serve test lint clean chromium screenshots

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/fleetcast demo

serve: $(STAMP)
	$(BIN)/fleetcast serve

# The dashboard's browser test drives Debian's Chromium (never a browser downloaded by Playwright).
# Installed here where apt-get can (as root); anywhere else the build goes on and that test skips, saying why.
chromium:
	@if [ ! -x $(CHROMIUM) ] && command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
		echo "installing Debian's chromium for the dashboard's browser test"; \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
			|| echo "could not install chromium: the dashboard's browser test will skip"; \
	fi

test: $(STAMP) chromium
	$(BIN)/python -m pytest -q

# The README's dashboard screenshots, from the browser test (docs/images/dashboard-*.png).
screenshots: $(STAMP) chromium
	FLEETCAST_DASHBOARD_SCREENSHOTS=docs/images $(BIN)/python -m pytest -q tests/dashboard/test_browser.py

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) .fleetcast
