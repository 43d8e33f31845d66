# `make demo` and `make test` work from a bare checkout: they create .venv, install sojourn
# with its dependencies and the Debian packages it needs, then run. A second run with nothing
# to install costs seconds (the stamp below is newer than pyproject.toml).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEBS   := libusb-1.0-0 libgl1
# Pinned versions for demo and test (pyproject.toml's ranges stay loose for pip users); `make lock`
# resolves the ranges afresh in a scratch virtualenv and writes them here.
LOCK   := constraints.txt

.PHONY: demo test bench schemas clean lock

# The demo's goals on nav_moderate: bench/nav.py's TrueWorld.legs(3, default_rng([7, 0]), lo=9, hi=13,
# min_detour_m=0.8) — 9–13 m apart, each where the straight line passes a rock too tall to climb and the
# shortest clear path is 0.8 m longer, clear of every rock at the goal (picked on the world's meshes).
NAV_WORLD := plugins/mars_world/worlds/nav_moderate.yaml
NAV_GOALS := waypoints=[{x: -11.0, y: -4.98, yaw: -2.717}, {x: -5.64, y: 6.07, yaw: 1.119}, {x: 5.28, y: 12.03, yaw: 0.5}]

$(STAMP): pyproject.toml $(LOCK) scripts/ensure-debs
	@scripts/ensure-debs $(DEBS)
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
		{ echo "error: sojourn needs Python >= 3.11 ($(PYTHON) is $$($(PYTHON) --version))"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -c $(LOCK) -e '.[test]'
	@touch $(STAMP)

lock:
	rm -rf .venv-lock && $(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python -m pip install -q --disable-pip-version-check '.[test]'
	{ head -2 $(LOCK); .venv-lock/bin/python -m pip freeze --exclude-editable | grep -v '^sojourn'; } > $(LOCK).new
	mv $(LOCK).new $(LOCK) && rm -rf .venv-lock
	@echo "wrote $(LOCK): run make test, then commit it"

# The whole mission (launch/mission.yaml): the figure-eight through the rock field with every
# sensor on, in lockstep, visual odometry and the RGB-D scan made live, and the SLAM on LiDAR +
# visual odometry mapping as the rover drives; then the error report and every sensor combination
# on the recording. Fast profile: 4x the thesis's speed and turn rate (0.2 m/s, 0.2 rad/s) at a 2 ms
# physics step (the thesis's 1 ms drives the same figure-eight to 1 % of the odometry's drift at twice
# the simulator's cost; the cameras' images differ in their last bits, so the figures are quoted over
# seeds of this profile: README, Results); the thesis's own is `sojourn launch launch/mission.yaml`.
FAST := --arg speed=0.2 --arg max_turn=0.2 --arg step=0.002
demo: $(STAMP)
	@rm -rf runs/demo && mkdir -p runs/demo
	@echo "demo: the mission, fast profile (0.2 m/s, 0.2 rad/s, 2 ms physics; the thesis drove at 0.05): the rover drives the"
	@echo "demo: figure-eight with every sensor on, live SLAM on LiDAR + visual odometry; the follower ends the run"
	$(BIN)/sojourn launch launch/mission.yaml --for 1500 $(FAST) --arg out=runs/demo/mission.mcap --arg maps=runs/demo/slam
	$(BIN)/sojourn info runs/demo/mission.mcap
	$(BIN)/sojourn eval runs/demo/mission.mcap --estimate rover/slam/pose --estimate rover/stereo/odom \
		--estimate rover/odom --anchor estimate --map runs/demo/slam/map.yaml -o runs/demo/report
	$(BIN)/sojourn experiment table runs/demo/mission.mcap -o runs/demo/experiments
	@echo "demo: autonomous navigation on nav_moderate (k = 0.10): three goals, each where the straight line runs"
	@echo "demo: into rocks, driven on the SLAM's pose (LiDAR on the gyro's heading and the visual odometry's distance)"
	@echo "demo: at 0.25 m/s, in lockstep"
	$(BIN)/sojourn launch launch/navigate.yaml --for 900 --arg world=$(NAV_WORLD) --arg '$(NAV_GOALS)' --arg speed=0.25 \
		--arg exit_after_waypoints=true --arg out=runs/demo/nav/navigate.mcap --arg maps=runs/demo/nav/slam
	$(BIN)/sojourn nav report runs/demo/nav/navigate.mcap -o runs/demo/nav --world $(NAV_WORLD)
	@echo "to watch a run live: .venv/bin/sojourn foxglove -n rover --urdf plugins/sim/rover.urdf in a second terminal,"
	@echo "  then ws://localhost:8765 in the Foxglove app (README, Watch it live)"
	@echo "results in runs/demo/:"
	@echo "  mission.mcap        the recording (open it in Foxglove, or sojourn replay it)"
	@echo "  slam/               the live SLAM's map (map.pgm + map.yaml, map_server format; map.png) and trajectory.tum"
	@echo "  report/report.md    position error of the live SLAM pose, the visual odometry and the odometer"
	@echo "  experiments/table.md  every sensor combination on this recording (the thesis's Table 7.10)"
	@echo "  nav/                the autonomous drive: navigate.mcap, report.md (a line per goal), navigation.png"

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python bench/bus.py
	$(BIN)/python bench/slam.py

schemas: $(STAMP)
	$(BIN)/sojourn schemas export

clean:
	rm -rf $(VENV) .venv-lock runs build *.egg-info
