# quad_ftc: `make demo` and `make test` set themselves up on first use (a .venv with the
# pinned dependencies and the package), then run. Later runs reuse the venv.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.quad_ftc-installed

# Every ROS 2 process started from here stays on this host unless the caller says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

# The report test renders the HTML page in Debian's Chromium (headless); installed here on
# first use, like the venv, so a fresh machine needs nothing by hand.
CHROMIUM := /usr/bin/chromium
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: all venv demo test test-fast test-hosts lint bench clean

all: test

$(STAMP): requirements.txt constraints.txt setup.py package.xml
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), \
	  "quad_ftc needs Python 3.11 (the ROS 2 Jazzy wheels are cp311), got " + sys.version' 
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==23.2.1
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@# setup.cfg puts executables where `ros2 run` looks (lib/quad_ftc/); the CLI also
	@# belongs on the venv's PATH.
	ln -sf ../lib/quad_ftc/quad-ftc $(VENV)/bin/quad-ftc
	touch $(STAMP)

venv: $(STAMP)

$(CHROMIUM):
	$(SUDO) apt-get update -qq
	DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq chromium

# Case 2 flown through the ROS 2 node graph (one process per node, recorded to MCAP bags
# under bags/) with each controller; prints both scorecards, where the bags are, and the
# report (figures overlaying both laws, one HTML page) drawn from the two bags.
demo: $(STAMP)
	$(VENV)/bin/quad-ftc fly --case case2 --controller nasmc --controller masmc --report

# TEST_WORKERS=2: the suite in two pytest-xdist processes, a test module to a worker
# (--dist loadscope: a module's shared flights are flown once), the modules that fly graphs
# first (conftest orders them; xdist's own reorder, by test count, would leave them for the
# end). Each graph test claims a ROS_DOMAIN_ID of its own (conftest), whatever its worker.
# 0 (the default): one process. Measured on this 2-core machine shared with other work
# (load average 9-12): 19:48 in one process, 18:59 in two, for 16 % more CPU time (each
# worker pays its own imports, offline flights and kernel loads): no gain while the cores
# are busy; try 2 on an idle machine.
TEST_WORKERS ?= 0
test: $(STAMP) $(CHROMIUM)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadscope --no-loadscope-reorder

# The unit and property tiers: the pure core, the bag layer, decoding, the ROS-free graph
# plumbing and the import layers; nothing spawns a node. Under a minute; run after each edit.
test-fast: $(STAMP)
	$(PY) -m pytest -q -m 'not graph and not slow and not two_hosts' test/core test/bag \
	  test/analysis test/ros test/graph/test_schedule.py test/test_layers.py

test-hosts: $(STAMP)
	$(PY) -m pytest -m two_hosts test/graph/test_hosts.py

lint: $(STAMP)
	$(PY) -m pytest test/test_flake8.py

bench: $(STAMP)
	$(PY) bench/bench_offline.py
	$(PY) bench/bench_graph.py
	$(PY) bench/bench_graph.py --composed
	$(PY) bench/bench_score.py
	$(PY) bench/bench_storage.py
	$(PY) bench/bench_campaign.py

clean:
	rm -rf $(VENV) build install log .pytest_cache
