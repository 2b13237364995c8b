"""Launch the DexGrasp node graph on a full ROS 2 install: ros2 launch dexgrasp_selector dexgrasp.launch.py.

Every node's names are relative, so the ``namespace`` argument moves the whole graph: by default it is
``dexgrasp`` (``/dexgrasp/plan_functional_grasp``, ``/dexgrasp/sample_grasps``, ...); two robots on one
domain are ``namespace:=robot1 hand:=allegro`` and ``namespace:=robot2 hand:=shadowhand``.
``ros2 launch ... --show-args`` lists the arguments with their descriptions. Here, where `launch` is not
installable, `run_graph` starts the same four executables with the same names and namespace.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = (
    ('namespace', 'dexgrasp', 'namespace of the whole graph: its services, action and topics live under it'),
    ('hand', 'allegro', 'hand used when a request names none: ezgripper, barrett, robotiq_3finger, allegro '
                        'or shadowhand'),
    ('cloud_topic', 'object_cloud', 'the object cloud every node subscribes to (sensor_msgs/PointCloud2, '
                                    'SensorDataQoS); relative names resolve in the namespace, e.g. '
                                    '/camera/object_cloud for a camera outside it'),
    ('device', 'cpu', 'torch device of the learned nodes (sampler, affordance): cpu, cuda or cuda:N'),
    ('physics_workers', '0', 'simulation worker processes of physics_node; 0: one per CPU core'),
    ('single_view', 'false', 'true: the cloud is one depth view in its camera frame (the frame origin is the '
                             'viewpoint): physics completes the unseen side, normals face the camera'),
)


def generate_launch_description():
    """Return the arguments and the four nodes, named as their executables name themselves."""
    namespace = LaunchConfiguration('namespace')
    hand = LaunchConfiguration('hand')
    cloud_topic = LaunchConfiguration('cloud_topic')
    device = LaunchConfiguration('device')
    workers = LaunchConfiguration('physics_workers')
    single_view = LaunchConfiguration('single_view')
    arguments = [DeclareLaunchArgument(name, default_value=default, description=description)
                 for name, default, description in ARGUMENTS]

    def node(package, executable, parameters):
        return Node(package=package, executable=executable, name=executable, namespace=namespace,
                    parameters=[{'cloud_topic': cloud_topic, **parameters}], output='screen')

    return LaunchDescription(arguments + [
        node('dexgrasp_sampler', 'sampler_node', {'hand': hand, 'device': device}),
        node('dexgrasp_physics', 'physics_node', {'workers': workers, 'single_view': single_view}),
        node('dexgrasp_affordance', 'affordance_node', {'device': device, 'single_view': single_view}),
        node('dexgrasp_selector', 'selector_node', {'hand': hand, 'single_view': single_view}),
    ])
