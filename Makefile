# The two entry points: `make demo` and `make test`. Both set up a venv on first use: .venv
# for ROS 2 Jazzy (the default), .venv-kilted for `make test ROS_DISTRO=kilted`.
PY      ?= python3
ROS_DISTRO ?= jazzy
REQS    := requirements-$(ROS_DISTRO).txt
ifeq ($(wildcard $(REQS)),)
$(error ROS_DISTRO=$(ROS_DISTRO): there is no $(REQS); use ROS_DISTRO=jazzy or ROS_DISTRO=kilted)
endif
VENV    := $(if $(filter jazzy,$(ROS_DISTRO)),.venv,.venv-$(ROS_DISTRO))
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
APT_PKGS := libegl1 libgl1-mesa-dri libopengl0 xvfb xauth iproute2 iptables
DURATION ?= 10
SOAK_DURATION ?= 600
# The nodes and tests read it (particle_sim/transport/distro.py), so it must match the venv.
export ROS_DISTRO

.PHONY: demo test lint pytest bench venv system-deps clean

demo: $(STAMP)
	$(BIN)/demo --duration $(DURATION)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q test

venv: $(STAMP)

$(STAMP): $(REQS) requirements-pip.txt requirements-workspace.txt requirements-dev.txt \
		setup.py setup.cfg package.xml
	@$(MAKE) --no-print-directory system-deps
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -r $(REQS) -r requirements-dev.txt
	$(BIN)/pip install -q -e .
	$(BIN)/python -m particle_sim.simulation.warmup  # numba compiles its kernels once, here
	touch $(STAMP)

# Headless GL, Xvfb for the window test, iproute2 and iptables for the multi-host test.
system-deps:
	@missing=$$(for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "installing system packages: $$missing"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	else \
		echo "missing system packages: $$missing"; \
		echo "install them with: sudo apt-get install $$missing"; \
	fi

# Every benchmark at full size, one after the other (the soak alone runs SOAK_DURATION s). Each
# prints its figures and their ratio to a baseline measured in the same run.
bench: $(STAMP)
	$(BIN)/python -m benchmarks.physics
	$(BIN)/python -m benchmarks.codec
	$(BIN)/python -m benchmarks.rate transport
	$(BIN)/python -m benchmarks.rate e2e
	$(BIN)/python -m benchmarks.rate storm
	$(BIN)/python -m benchmarks.render
	$(BIN)/python -m benchmarks.bag --e2e
	$(BIN)/python -m benchmarks.bag_integrity
	$(BIN)/python -m benchmarks.shards
	$(BIN)/python -m benchmarks.params --executors events single
	$(BIN)/python -m benchmarks.cloud local
	$(BIN)/python -m benchmarks.cloud deserialize
	$(BIN)/python -m benchmarks.cloud bag
	$(BIN)/python -m benchmarks.cloud hosts  # root: network namespaces (skipped otherwise)
	$(BIN)/python -m benchmarks.stall --player
	$(BIN)/python -m benchmarks.soak --duration $(SOAK_DURATION)

clean:
	rm -rf .venv .venv-kilted build install log out
