# DexGrasp: the two commands of the README, and the bootstrap they both stand on.
SHELL := /bin/bash
ENV := source scripts/env.sh
PYTEST_ARGS ?=

.PHONY: bootstrap test run hands clean

bootstrap:
	bash scripts/bootstrap.sh

# Everything a fresh machine needs, then the whole test suite (unit, process-level over DDS, lint).
test: bootstrap
	$(ENV) && python -m pytest $(PYTEST_ARGS)

# The main job: the four nodes as processes, "grasp the mug for 'pour'" with Allegro (out/plan.png).
run: bootstrap
	$(ENV) && mkdir -p out && scripts/ros2run dexgrasp_selector run_graph --affordance pour --hand allegro \
		--out out/plan.png --logs out/graph_logs

# The five hands with their labelled point clouds (out/hands.png).
hands: bootstrap
	$(ENV) && mkdir -p out && scripts/ros2run dexgrasp_hands render_hands --out out/hands.png

clean:
	rm -rf build install log
