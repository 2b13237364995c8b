"""physics_node over real DDS: good and bad ValidateGrasps requests, and it keeps serving."""
import numpy as np
import pytest

from node_process import physics_node_process
from ros_handshake import handshake

DOMAIN_ID = '53'


@pytest.fixture(scope='module')
def node_client(cache_dir):
    with physics_node_process(DOMAIN_ID, cache_dir):
        import rclpy
        from dexgrasp_msgs.srv import ValidateGrasps
        rclpy.init()
        node = rclpy.create_node('physics_test_client')
        client = node.create_client(ValidateGrasps, '/dexgrasp/validate_grasps')
        assert client.wait_for_service(timeout_sec=60.0), 'physics_node did not come up'
        handshake(node, client, ValidateGrasps.Request())
        yield node, client
        node.destroy_node()
        rclpy.shutdown()


def _call(node_client, request, timeout_s=60.0):
    import rclpy
    node, client = node_client
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    assert future.done(), 'no answer from physics_node'
    return future.result()


def _request(cylinder, grasps, with_mesh=True, points=None):
    from dexgrasp_hands.cloud_msgs import xyz_to_cloud
    from dexgrasp_hands.grasp_msgs import grasp_set_to_msg
    from dexgrasp_hands.hand_model import HandModel
    from dexgrasp_hands.objects import sample_object_cloud
    from dexgrasp_msgs.srv import ValidateGrasps
    from geometry_msgs.msg import Point
    from shape_msgs.msg import MeshTriangle
    from std_msgs.msg import Header
    header = Header(frame_id='object')
    request = ValidateGrasps.Request()
    points = sample_object_cloud(cylinder, 1024).points if points is None else points
    request.cloud = xyz_to_cloud(points, header)
    if with_mesh:
        request.mesh.vertices = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in cylinder.vertices]
        request.mesh.triangles = [MeshTriangle(vertex_indices=[int(i) for i in f]) for f in cylinder.faces]
    request.grasps = grasp_set_to_msg(grasps, HandModel(grasps.hand).joint_names, header, 'test')
    return request


def _far(hand='ezgripper', dof=4):
    from dexgrasp_hands.grasp_set import GraspSet
    return GraspSet(hand, np.eye(3)[None], [[0.5, 0.0, 0.0]], np.zeros((1, dof)))


def test_good_request_is_judged(node_client, cylinder):
    response = _call(node_client, _request(cylinder, _far()))
    assert response.success, response.message
    assert response.num_valid == 0 and len(response.grasps.grasps) == 1
    quality = response.grasps.grasps[0].quality
    assert quality.physics_checked and not quality.physics_valid
    assert list(quality.test_directions) == ['+x', '-x', '+y', '-y', '+z', '-z']
    np.testing.assert_allclose(quality.displacement_m, 0.25, atol=0.005)
    assert quality.physics_protocol == 'paper'


def test_cloud_only_request_reconstructs_the_mesh(node_client, cylinder):
    response = _call(node_client, _request(cylinder, _far(), with_mesh=False))
    assert response.success, response.message


def test_bad_requests_get_reasons_and_the_node_keeps_serving(node_client, cylinder):
    from dexgrasp_hands.hand_model import HandModel
    unknown = _request(cylinder, _far())
    unknown.grasps.grasps[0].hand_name = 'pr2_gripper'
    wrong_joints = _request(cylinder, _far())
    wrong_joints.grasps.grasps[0].posture.name = HandModel('ezgripper').joint_names[:3]
    wrong_joints.grasps.grasps[0].posture.position = [0.0, 0.0, 0.0]
    nan_cloud = _request(cylinder, _far(), with_mesh=False, points=np.full((200, 3), np.nan))
    flat_cloud = _request(cylinder, _far(), with_mesh=False,
                          points=np.c_[np.random.default_rng(0).random((300, 2)) * 0.1, np.zeros(300)])
    empty = _request(cylinder, _far())
    empty.grasps.grasps = []
    for request, expected in ((unknown, 'unknown hand'), (wrong_joints, 'missing'), (nan_cloud, 'NaN'),
                              (flat_cloud, 'planar'), (empty, 'empty')):
        response = _call(node_client, request)
        assert not response.success and expected in response.message, response.message
    assert _call(node_client, _request(cylinder, _far())).success
