"""Every node announces a 1 s DDS lease unless the user chose otherwise (dexgrasp_hands.ros_node)."""
from pathlib import Path
import xml.etree.ElementTree as ElementTree

from dexgrasp_hands.ros_node import DDS_PROFILE_VARIABLES, PEER_LEASE_SWITCH, use_peer_lease


def test_a_node_loads_the_short_lease_profile_by_default():
    environ = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    profile = use_peer_lease(environ)
    assert profile is not None and all(environ[name] == profile for name in DDS_PROFILE_VARIABLES)
    namespace = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    lease = ElementTree.parse(Path(profile)).find('.//p:leaseDuration', namespace)
    assert lease.find('p:sec', namespace).text == '1' and lease.find('p:nanosec', namespace).text == '0'


def test_a_users_profile_the_switch_and_other_middlewares_are_left_alone():
    mine = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp', 'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'}
    assert use_peer_lease(mine) is None and mine['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/etc/mine.xml'
    assert use_peer_lease({PEER_LEASE_SWITCH: 'dds'}) is None
    cyclone = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert use_peer_lease(cyclone) is None and not set(DDS_PROFILE_VARIABLES) & set(cyclone)
