# DexGrasp: the two commands of the README, and the bootstrap they both stand on.
SHELL := /bin/bash
ENV := source scripts/env.sh
PYTEST_ARGS ?=

.PHONY: bootstrap test run run-single-view hands clean

bootstrap:
	bash scripts/bootstrap.sh

# Everything a fresh machine needs, then the whole test suite (unit, process-level over DDS, lint).
test: bootstrap
	$(ENV) && python -m pytest $(PYTEST_ARGS)

# The main job: the four nodes as processes, "grasp the mug for 'pour'" with Allegro (out/plan.png).
run: bootstrap
	$(ENV) && mkdir -p out && scripts/ros2run dexgrasp_selector run_graph --affordance pour --hand allegro \
		--out out/plan.png --logs out/graph_logs

# The same request on one depth-camera view of the mug, in the camera's optical frame (out/plan_single_view.png).
run-single-view: bootstrap
	$(ENV) && mkdir -p out && scripts/ros2run dexgrasp_selector run_graph --affordance pour --hand allegro \
		--single-view --cloud src/dexgrasp_selector/examples/mug_single_view.npz --frame camera_optical_frame \
		--out out/plan_single_view.png --logs out/graph_logs_single_view

# The five hands with their labelled point clouds (out/hands.png).
hands: bootstrap
	$(ENV) && mkdir -p out && scripts/ros2run dexgrasp_hands render_hands --out out/hands.png

clean:
	rm -rf build install log
