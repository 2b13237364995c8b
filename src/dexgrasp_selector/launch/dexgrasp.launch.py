"""Launch the DexGrasp node graph on a full ROS 2 install: ros2 launch dexgrasp_selector dexgrasp.launch.py.

Arguments: hand (default allegro), cloud_topic (the object cloud the selector keeps for empty requests),
device (cpu or cuda for the learned nodes). Here, where `launch` is not installable, `run_graph` starts the
same four executables as processes.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the four nodes with their main parameters."""
    hand = LaunchConfiguration('hand')
    cloud_topic = LaunchConfiguration('cloud_topic')
    device = LaunchConfiguration('device')
    return LaunchDescription([
        DeclareLaunchArgument('hand', default_value='allegro'),
        DeclareLaunchArgument('cloud_topic', default_value='object_cloud'),
        DeclareLaunchArgument('device', default_value='cpu'),
        Node(package='dexgrasp_sampler', executable='sampler_node', name='sampler_node',
             parameters=[{'hand': hand, 'device': device}]),
        Node(package='dexgrasp_physics', executable='physics_node', name='physics_node'),
        Node(package='dexgrasp_affordance', executable='affordance_node', name='affordance_node',
             parameters=[{'device': device}]),
        Node(package='dexgrasp_selector', executable='selector_node', name='selector_node',
             parameters=[{'hand': hand, 'cloud_topic': cloud_topic}]),
    ])
