# One entry point for every check; CI (.ci/run) calls these too.
# Each target creates .venv and installs the project on first use.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
PYTEST_WORKERS ?= auto

.PHONY: demo serve test lint format check-migrations browser node-packages bench clean firmware

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[server,dev,rover,postgres,redis]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/marsyard demo

serve: $(STAMP)
	$(BIN)/marsyard serve

# Chromium for the browser tests, from Debian's packages, where it is missing and we may install.
browser:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	  || echo "chromium is not installed: the browser tests will be skipped"; }

# axe-core for the browser tests' accessibility checks, from the npm registry at a pinned version.
AXE_VERSION := 4.10.2
AXE := tests/web/vendor/axe-core-$(AXE_VERSION)/axe.min.js
$(AXE):
	@mkdir -p $(dir $@) && tmp=$$(mktemp -d) && trap 'rm -rf $$tmp' EXIT && \
	( cd $$tmp && npm pack --silent axe-core@$(AXE_VERSION) >/dev/null && tar xzf axe-core-$(AXE_VERSION).tgz ) && \
	cp $$tmp/package/axe.min.js $$tmp/package/LICENSE $(dir $@) \
	|| echo "axe-core could not be fetched: the accessibility checks will be skipped"

# Lichtblick's rosbridge libraries, pinned in tests/node, for the Foxglove/Lichtblick tests.
node-packages:
	@test -f tests/node/node_modules/@lichtblick/roslibjs/package.json || \
	  { command -v npm >/dev/null 2>&1 && (cd tests/node && npm ci --no-audit --no-fund --silent) \
	  || echo "node or npm is missing: the Foxglove/Lichtblick tests will be skipped"; }

# A few of the tests marked `backends` again on PostgreSQL and the Redis bus (tests/backends.py):
# the whole marked pass is `pytest --backend=postgres-redis` (README, "Many processes").
BACKEND_TESTS := tests/server/accounts/test_users.py tests/server/accounts/test_sessions.py \
  tests/server/accounts/test_credential_path.py \
  tests/server/domains/test_mission_list_reads.py::test_writes_by_another_database_show_in_the_next_read \
  tests/server/domains/test_member_list_reads.py::test_writes_by_another_database_show_in_the_next_read \
  tests/server/domains/test_smoke_runs.py tests/server/domains/test_read_answers.py \
  tests/server/domains/test_messages_page.py \
  tests/server/link/test_mission_edits.py \
  tests/server/link/test_flow.py::test_command_crosses_the_uplink_after_its_delay

# worksteal: a worker that runs out takes tests from the other, so the long modules (run first,
# tests/conftest.py) do not leave one worker finishing alone
test: $(STAMP) browser $(AXE) node-packages
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist worksteal -q
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist worksteal -q --backend=postgres-redis $(BACKEND_TESTS)

lint: $(STAMP)
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/lint-imports
	$(MAKE) --no-print-directory check-migrations

# The models and the migrations must never drift: upgrade a scratch database, then compare.
check-migrations: $(STAMP)
	@tmp=$$(mktemp -d) && trap 'rm -rf $$tmp' EXIT && \
	MARSYARD_DATABASE_URL=sqlite+aiosqlite:///$$tmp/check.db $(BIN)/alembic upgrade head && \
	MARSYARD_DATABASE_URL=sqlite+aiosqlite:///$$tmp/check.db $(BIN)/alembic check

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# The rover's Arduino firmware (gcc-avr and avr-libc): rover_agent/firmware/build/rover.hex.
# Flash it with: make -C rover_agent/firmware flash PORT=/dev/ttyACM0
firmware:
	$(MAKE) -C rover_agent/firmware

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
