"""RViz markers of a plan: the posed hand's meshes, the affordance heat map and the contact region."""
import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from dexgrasp_hands.cloud_msgs import cloud_to_fields
from dexgrasp_hands.grasp_msgs import msg_to_grasp_set
from dexgrasp_msgs.msg import GraspArray

FINGER_RGB = ((0.5, 0.5, 0.5), (0.84, 0.15, 0.16), (0.12, 0.47, 0.71), (0.17, 0.63, 0.17), (1.0, 0.5, 0.05),
              (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.09, 0.75, 0.81))


def _heat(score: float) -> ColorRGBA:
    score = float(np.clip(score, 0.0, 1.0))
    return ColorRGBA(r=score, g=0.2 * (1 - score), b=1.0 - score, a=1.0)


def _points(values) -> list:
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in values]


def hand_markers(grasp, hand_model, header, namespace: str = 'hand') -> list:
    """TRIANGLE_LIST markers of the posed hand's collision meshes, one per finger label."""
    grasp_set = msg_to_grasp_set(GraspArray(header=header, grasps=[grasp]), hand_model.joint_names)
    triangles_by_label = {}
    for mesh, label in hand_model.posed_meshes(hand_model.config_from_grasp_set(grasp_set)):
        triangles_by_label.setdefault(label, []).append(mesh.vertices[mesh.faces].reshape(-1, 3))
    markers = []
    for label, triangles in sorted(triangles_by_label.items()):
        r, g, b = FINGER_RGB[label % len(FINGER_RGB)]
        marker = Marker(header=header, ns=namespace, id=label, type=Marker.TRIANGLE_LIST, action=Marker.ADD)
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = marker.scale.z = 1.0
        marker.color = ColorRGBA(r=r, g=g, b=b, a=0.8)
        marker.points = _points(np.concatenate(triangles))
        markers.append(marker)
    return markers


def affordance_marker(affordance_map, point_size_m: float = 0.004) -> Marker:
    """POINTS marker of the object cloud coloured by affordance score (blue 0 .. red 1)."""
    fields = cloud_to_fields(affordance_map.cloud)
    marker = Marker(header=affordance_map.header, ns='affordance', id=0, type=Marker.POINTS,
                    action=Marker.ADD)
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = point_size_m
    marker.points = _points(np.stack([fields['x'], fields['y'], fields['z']], axis=-1))
    marker.colors = [_heat(score) for score in fields['score']]
    return marker


def contact_marker(header, contact_points, point_size_m: float = 0.006) -> Marker:
    """Black POINTS marker of the chosen grasp's contact region."""
    marker = Marker(header=header, ns='contact', id=0, type=Marker.POINTS, action=Marker.ADD)
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = point_size_m
    marker.color = ColorRGBA(r=0.0, g=0.0, b=0.0, a=1.0)
    marker.points = _points(contact_points if contact_points is not None else [])
    return marker


def plan_markers(result, hand_model) -> MarkerArray:
    """All markers of a finished plan, in the frame of the request's cloud."""
    header = result.candidates.header
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    markers += hand_markers(result.best, hand_model, header)
    markers.append(affordance_marker(result.affordance_map))
    markers.append(contact_marker(header, result.contact_points))
    return MarkerArray(markers=markers)
