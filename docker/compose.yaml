# The four DexGrasp nodes as four containers on one DDS domain (host networking, so Fast DDS discovery
# works as on one machine). Not run in this project's CI (no Docker engine there).
#   docker build -f docker/Dockerfile -t dexgrasp .
#   DEXGRASP_ASSETS_HOST=/path/to/assets docker compose -f docker/compose.yaml up
#   ros2 service call /dexgrasp/plan_functional_grasp dexgrasp_msgs/srv/PlanFunctionalGrasp \
#       "{affordance: 'pour', hand: 'allegro'}"      # uses the latest cloud on /dexgrasp/object_cloud
# Each node runs in namespace /dexgrasp with its executable's name, as the launch file starts it; set
# DEXGRASP_NAMESPACE to run a second graph (another robot) on the same domain.
x-node: &node
  image: dexgrasp
  network_mode: host
  ipc: host
  environment:
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"
    RMW_IMPLEMENTATION: rmw_fastrtps_cpp
    DEXGRASP_ASSETS: /assets
  volumes:
    - "${DEXGRASP_ASSETS_HOST:-../../shared/assets}:/assets:ro"
  restart: unless-stopped

services:
  sampler:
    <<: *node
    command: ["ros2", "run", "dexgrasp_sampler", "sampler_node", "--ros-args", "-r", "__ns:=/${DEXGRASP_NAMESPACE:-dexgrasp}"]
  physics:
    <<: *node
    command: ["ros2", "run", "dexgrasp_physics", "physics_node", "--ros-args", "-r", "__ns:=/${DEXGRASP_NAMESPACE:-dexgrasp}"]
  affordance:
    <<: *node
    command: ["ros2", "run", "dexgrasp_affordance", "affordance_node", "--ros-args", "-r", "__ns:=/${DEXGRASP_NAMESPACE:-dexgrasp}"]
  selector:
    <<: *node
    command: ["ros2", "run", "dexgrasp_selector", "selector_node", "--ros-args", "-r", "__ns:=/${DEXGRASP_NAMESPACE:-dexgrasp}"]
