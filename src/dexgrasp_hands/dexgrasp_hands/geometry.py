"""Collision geometry of a hand link, read from its URDF, as trimesh meshes in the link frame."""
from dataclasses import dataclass
from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
import trimesh
from trimesh.transformations import euler_matrix


@dataclass
class LinkCollision:
    """The collision meshes of one link, already placed by their URDF <origin> in the link frame."""

    link: str
    meshes: list

    def merged(self) -> trimesh.Trimesh:
        """Return all pieces of the link as one mesh."""
        return trimesh.util.concatenate(self.meshes) if len(self.meshes) > 1 else self.meshes[0]


def _origin_matrix(element) -> np.ndarray:
    origin = element.find('origin') if element is not None else None
    xyz = [0.0, 0.0, 0.0]
    rpy = [0.0, 0.0, 0.0]
    if origin is not None:
        xyz = [float(v) for v in origin.get('xyz', '0 0 0').split()]
        rpy = [float(v) for v in origin.get('rpy', '0 0 0').split()]
    # URDF rpy is fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll), trimesh's 'sxyz'.
    matrix = euler_matrix(*rpy, axes='sxyz')
    matrix[:3, 3] = xyz
    return matrix


def _geometry_mesh(geometry, urdf_dir: Path) -> trimesh.Trimesh:
    shape = geometry[0]
    if shape.tag == 'box':
        return trimesh.creation.box(extents=[float(v) for v in shape.get('size').split()])
    if shape.tag == 'sphere':
        return trimesh.creation.icosphere(subdivisions=2, radius=float(shape.get('radius')))
    if shape.tag == 'cylinder':
        return trimesh.creation.cylinder(radius=float(shape.get('radius')), height=float(shape.get('length')),
                                         sections=24)
    if shape.tag == 'mesh':
        mesh = trimesh.load(urdf_dir / shape.get('filename'), force='mesh', process=True)
        scale = shape.get('scale')
        if scale:
            mesh.apply_scale([float(v) for v in scale.split()])
        return mesh
    raise ValueError(f'unsupported collision geometry <{shape.tag}> in {urdf_dir}')


def read_link_collisions(urdf_path: Path, ignored_links=()) -> dict:
    """Return {link name: LinkCollision} for every link of the URDF that has collision geometry."""
    root = ET.parse(urdf_path).getroot()
    collisions = {}
    for link in root.findall('link'):
        name = link.get('name')
        if name in ignored_links:
            continue
        meshes = []
        for collision in link.findall('collision'):
            geometry = collision.find('geometry')
            if geometry is None or len(geometry) == 0:
                continue
            mesh = _geometry_mesh(geometry, urdf_path.parent)
            mesh.apply_transform(_origin_matrix(collision))
            meshes.append(mesh)
        if meshes:
            collisions[name] = LinkCollision(name, meshes)
    return collisions
