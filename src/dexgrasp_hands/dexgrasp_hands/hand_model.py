"""Batched, differentiable kinematics of one MultiDex hand, and its labelled surface point cloud.

Conventions (shared by every DexGrasp package):

* ``config`` (B, 6 + dof): the URDF's full configuration, ``[move_x, move_y, move_z, rot_r, rot_p, rot_y,
  theta...]``. The virtual joints are chained translation, then rotation about x, y, z: the base link's
  pose is ``(R, t)`` with ``R = Rx(r) Ry(p) Rz(y)`` and ``t = (move_x, move_y, move_z)``.
* ``pose``: ``(R (B, 3, 3), t (B, 3), theta (B, dof))``, the base link's pose in the object frame and the
  hand's own joint angles (URDF names and order of ``HandModel.joint_names``, radians; ``<mimic>`` tags are
  ignored, every joint is free, as in MultiDex).
* ``h`` (B, 27): the paper's pose vector ``(t, theta)`` with theta zero-padded to 24, and ``mask`` (27,) that
  is 1 for translation and real joints. ``canonical_h`` expresses a grasp in the object frame rotated by
  ``R^-1`` (so the hand's rotation is the identity): ``h = (R^T t, theta)``.
"""
from dataclasses import dataclass
import numpy as np
import pytorch_kinematics as pk
import torch
import trimesh

from .assets import asset_path
from .geometry import read_link_collisions
from .hand_specs import hand_spec, HandSpec, POSE_DIM, VIRTUAL_JOINTS
from .sdf_grid import SdfGrids

_PAD_NORMAL_COS = 0.5      # pad points face within 60 deg of the direction the link moves when closing
_MIN_POINTS_PER_LINK = 8   # every link, however small, shows up in the hand cloud
_SDF_GRID_SIZE = 40        # samples per axis of each link's signed distance grid
_SDF_MARGIN_M = 0.01       # the grid reaches this far beyond the link's bounding box


class HandInputError(ValueError):
    """A pose, configuration or point set of the wrong shape or with non-finite values."""


def _check_tensor(name: str, value: torch.Tensor, trailing: tuple) -> None:
    if value.dim() != len(trailing) + 1 or tuple(value.shape[1:]) != trailing:
        expected = ', '.join(map(str, trailing))
        raise HandInputError(f'{name} has shape {tuple(value.shape)}; expected (B, {expected})')
    if not torch.isfinite(value).all():
        raise HandInputError(f'{name} has NaN or inf values')


@dataclass
class HandCloud:
    """A posed hand point cloud: points and outward normals (B, N, 3); labels and link index (N,)."""

    points: torch.Tensor
    normals: torch.Tensor
    finger_labels: torch.Tensor
    link_index: torch.Tensor


class HandModel:
    """Kinematics and surface points of one hand, batched and differentiable (torch)."""

    def __init__(self, hand, device='cpu', dtype=torch.float32, n_surface_points: int = 1024, seed: int = 0):
        """Load the hand's URDF; sample ``n_surface_points`` by area over its collision meshes."""
        self.spec: HandSpec = hand_spec(hand)
        self.device = torch.device(device)
        self.dtype = dtype
        self.urdf_path = asset_path(self.spec.urdf)
        self.chain = _build_chain(self.urdf_path).to(device=self.device, dtype=dtype)
        all_joints = self.chain.get_joint_parameter_names()
        if tuple(all_joints[:6]) != VIRTUAL_JOINTS:
            raise ValueError(f'{self.urdf_path}: expected the six virtual joints first, got {all_joints[:6]}')
        self.joint_names = list(all_joints[6:])
        self.dof = len(self.joint_names)
        lower, upper = self.chain.get_joint_limits()
        self.lower = torch.as_tensor(lower[6:], device=self.device, dtype=dtype)
        self.upper = torch.as_tensor(upper[6:], device=self.device, dtype=dtype)
        self.mask = torch.zeros(POSE_DIM, device=self.device, dtype=dtype)
        self.mask[:3 + self.dof] = 1.0
        # +1 / -1: the direction that closes each flexion joint; 0 for spread joints (HandSpec's table)
        self.closing_signs = torch.tensor([self.spec.closing_sign(name) for name in self.joint_names],
                                          device=self.device, dtype=dtype)
        # +1 / -1 for the spread joints that close a scissor grasp, 0 elsewhere (HandSpec.scissor_joints)
        self.scissor_signs = torch.tensor([self.spec.scissor_sign(name) for name in self.joint_names],
                                          device=self.device, dtype=dtype)
        self._build_surface(n_surface_points, seed)

    # ------------------------------------------------------------------ conversions
    @property
    def name(self) -> str:
        """Hand name, e.g. ``allegro``."""
        return self.spec.name

    @property
    def class_id(self) -> int:
        """Class id in the paper's order (0 EZGripper ... 4 ShadowHand)."""
        return self.spec.class_id

    def config_from_pose(self, rotation: torch.Tensor, translation: torch.Tensor, theta: torch.Tensor):
        """Return the URDF configuration (B, 6 + dof) of base pose (R, t) and joint angles theta."""
        _check_tensor('rotation', rotation, (3, 3))
        _check_tensor('translation', translation, (3,))
        _check_tensor('theta', theta, (self.dof,))
        euler = pk.matrix_to_euler_angles(rotation, 'XYZ')
        return torch.cat([translation, euler, theta], dim=-1)

    def config_from_canonical_h(self, h: torch.Tensor) -> torch.Tensor:
        """Return the URDF configuration (B, 6 + dof) of canonical poses h (B, 27): identity base rotation.

        (``canonical_h``'s frame: the object rotated by R^-1, so only the translation and joints remain.)
        """
        return torch.cat([h[:, :3], h.new_zeros(len(h), 3), h[:, 3:3 + self.dof]], dim=1)

    def config_from_grasp_set(self, grasps) -> torch.Tensor:
        """Return the configurations (N, 6 + dof) of a GraspSet of this hand, in the model's dtype."""
        if grasps.hand != self.name:
            raise HandInputError(f'grasp set is for {grasps.hand}; this model is {self.name}')
        as_tensor = dict(device=self.device, dtype=self.dtype)
        return self.config_from_pose(torch.as_tensor(grasps.rotation, **as_tensor),
                                     torch.as_tensor(grasps.translation, **as_tensor),
                                     torch.as_tensor(grasps.theta, **as_tensor))

    def pose_from_config(self, config: torch.Tensor):
        """Return (R, t, theta) of a URDF configuration (B, 6 + dof)."""
        _check_tensor('config', config, (6 + self.dof,))
        rotation = pk.euler_angles_to_matrix(config[:, 3:6], 'XYZ')
        return rotation, config[:, :3], config[:, 6:]

    def h_from_pose(self, translation: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        """Return the padded pose vector h (B, 27) = (t, theta, 0...)."""
        _check_tensor('translation', translation, (3,))
        _check_tensor('theta', theta, (self.dof,))
        padding = translation.new_zeros(translation.shape[0], POSE_DIM - 3 - self.dof)
        return torch.cat([translation, theta, padding], dim=-1)

    def pose_from_h(self, h: torch.Tensor):
        """Return (t, theta) of a padded pose vector (B, 27); padded entries are ignored."""
        _check_tensor('h', h, (POSE_DIM,))
        return h[:, :3], h[:, 3:3 + self.dof]

    def canonical_h(self, rotation: torch.Tensor, translation: torch.Tensor, theta: torch.Tensor):
        """Return h in the object frame rotated by R^-1 (the frame MultiHandDiffuser sees)."""
        _check_tensor('rotation', rotation, (3, 3))
        local_translation = torch.einsum('bji,bj->bi', rotation, translation)  # R^T t
        return self.h_from_pose(local_translation, theta)

    def pose_from_canonical_h(self, h: torch.Tensor, rotation: torch.Tensor):
        """Inverse of canonical_h: (R, R t', theta) from h = (t', theta) and the rotation R."""
        _check_tensor('rotation', rotation, (3, 3))
        local_translation, theta = self.pose_from_h(h)
        return rotation, torch.einsum('bij,bj->bi', rotation, local_translation), theta

    def clamp_theta(self, theta: torch.Tensor) -> torch.Tensor:
        """Clamp joint angles to the URDF limits."""
        return torch.maximum(torch.minimum(theta, self.upper), self.lower)

    def normalize_theta(self, theta: torch.Tensor) -> torch.Tensor:
        """Map joint limits to [-1, 1]."""
        return 2.0 * (theta - self.lower) / (self.upper - self.lower) - 1.0

    def denormalize_theta(self, theta_normalized: torch.Tensor) -> torch.Tensor:
        """Map [-1, 1] back to joint angles."""
        return self.lower + (theta_normalized + 1.0) * 0.5 * (self.upper - self.lower)

    def pregrasp_theta(self, theta: torch.Tensor) -> torch.Tensor:
        """Return the opened posture for the approach: closing joints opened to straight, spreads kept.

        A flexion or scissor joint goes to 0 (the straight finger in every URDF here, clamped to the limits)
        unless the grasp has it open further than that, so the approach never closes a finger past the
        grasp. Which side is "open" is the joint's closing sign: on the Robotiq-3F it is the positive side.
        """
        straight = self.clamp_theta(torch.zeros_like(theta))
        signs = (self.closing_signs + self.scissor_signs).to(theta.device, theta.dtype)
        opened = torch.where(signs > 0, torch.minimum(theta, straight), torch.maximum(theta, straight))
        return torch.where(signs == 0, theta, opened)

    def random_theta(self, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Uniformly random joint angles within the limits (B, dof)."""
        unit = torch.rand(batch, self.dof, generator=generator, dtype=self.dtype).to(self.device)
        return self.lower + unit * (self.upper - self.lower)

    # ------------------------------------------------------------------ kinematics
    def joints_moving_links(self) -> dict:
        """Collision link name -> the frozenset of joints that move it (those on its path to the root)."""
        above = {}

        def walk(frame, joints):
            joints = joints | {frame.joint.name}
            above[frame.link.name] = joints
            for child in frame.children:
                walk(child, joints)
        walk(self.chain._root, frozenset())
        return {link: above[link] for link in self.collision_links}

    def link_transforms(self, config: torch.Tensor) -> torch.Tensor:
        """Return the world transforms (B, L, 4, 4) of the links with collision geometry."""
        _check_tensor('config', config, (6 + self.dof,))
        # the tensor API, not forward_kinematics(): that builds a dict of Transform3d through Tensor.item(),
        # which costs time per call and breaks torch.compile's graph (synthesize_grasps --compile)
        frames = self.chain.forward_kinematics_tensor(torch.atleast_2d(config))      # (frames, B, 4, 4)
        return frames[self._frame_indices].transpose(0, 1)

    def surface_cloud(self, config: torch.Tensor) -> HandCloud:
        """Return the posed surface points with normals and finger labels."""
        transforms = self.link_transforms(config)[:, self.surface_link_index]          # (B, N, 4, 4)
        rotations, translations = transforms[..., :3, :3], transforms[..., :3, 3]
        points = torch.einsum('bnij,nj->bni', rotations, self.surface_points_local) + translations
        normals = torch.einsum('bnij,nj->bni', rotations, self.surface_normals_local)
        return HandCloud(points, normals, self.surface_finger_labels, self.surface_link_index)

    def contact_candidates(self, config: torch.Tensor, mode: str = 'flexion') -> torch.Tensor:
        """Return the posed pad points (B, K, 3) of grasp mode ``mode``, the candidates for contacts."""
        cloud = self.surface_cloud(config)
        return cloud.points[:, self.pad_index(mode)]

    def pad_index(self, mode: str = 'flexion') -> torch.Tensor:
        """Return the indices into the surface cloud of the pads of grasp mode ``mode`` (HandSpec)."""
        if mode not in self.pad_indices:
            raise HandInputError(f'{self.name} has no grasp mode {mode!r}; it has {list(self.pad_indices)}')
        return self.pad_indices[mode]

    def approach_axis(self, config: torch.Tensor) -> torch.Tensor:
        """Return the unit direction (B, 3) the palm faces, the way the hand approaches an object."""
        _check_tensor('config', config, (6 + self.dof,))
        frames = self.chain.forward_kinematics(config, frame_indices=self._palm_frame_index)
        palm = frames[self.spec.palm_link]
        axis = torch.as_tensor(self.spec.approach_axis, device=self.device, dtype=self.dtype)
        return palm.get_matrix()[:, :3, :3] @ axis

    def signed_distance_to_hand(self, points: torch.Tensor, config: torch.Tensor) -> torch.Tensor:
        """Signed distance (B, M) of points (B, M, 3) to the posed hand: positive outside, negative inside.

        Each link's signed distance field is precomputed on a grid in the link frame (Open3D, exact for
        watertight link meshes) and interpolated trilinearly, so the result is differentiable in both the
        points and the configuration. Beyond a link's grid the distance to the grid box is added.
        """
        if points.dim() != 3 or points.shape[-1] != 3:
            raise HandInputError(f'points has shape {tuple(points.shape)}; expected (B, M, 3)')
        if not torch.isfinite(points).all():
            raise HandInputError('points has NaN or inf values')
        transforms = self.link_transforms(config)                                       # (B, L, 4, 4)
        rotations, translations = transforms[..., :3, :3], transforms[..., :3, 3]
        local = torch.einsum('blji,blmj->lbmi', rotations, points.unsqueeze(1) - translations.unsqueeze(2))
        n_links, batch, n_points, _ = local.shape
        distance = self._link_sdf.query(local.reshape(n_links, batch * n_points, 3))
        return distance.amin(dim=0).view(batch, n_points)

    def signed_distance_to_object(self, config: torch.Tensor, object_points: torch.Tensor,
                                  object_normals: torch.Tensor) -> torch.Tensor:
        """Signed distance (B, N) of every hand surface point to an object cloud with outward normals."""
        cloud = self.surface_cloud(config)
        return _signed_distance(cloud.points, object_points, object_normals)

    def penetration_depth(self, config: torch.Tensor, object_sdf: SdfGrids,
                          object_points: torch.Tensor) -> torch.Tensor:
        """Deepest interpenetration (B,) of hand and object, metres (0 when they do not overlap).

        Hand surface points inside the object are measured with the object's signed distance grid (see
        ``objects.object_sdf``), object surface points inside the hand with the hand's link grids.
        """
        hand_points = self.surface_cloud(config).points
        hand_in_object = (-object_sdf.signed_distance(hand_points)).clamp(min=0).amax(dim=1)
        batch_points = object_points.expand(config.shape[0], -1, -1)
        object_in_hand = (-self.signed_distance_to_hand(batch_points, config)).clamp(min=0).amax(dim=1)
        return torch.maximum(hand_in_object, object_in_hand)

    def posed_meshes(self, config: torch.Tensor, index: int = 0) -> list:
        """Return [(trimesh, finger label)] of one configuration of the batch, for rendering and export."""
        transforms = self.link_transforms(config)[index].detach().cpu().numpy()
        meshes = []
        for link, transform in zip(self.collision_links, transforms):
            mesh = self._link_meshes[link].copy()
            mesh.apply_transform(transform)
            meshes.append((mesh, self.spec.finger_label(link)))
        return meshes

    # ------------------------------------------------------------------ set-up
    def _build_surface(self, n_points: int, seed: int) -> None:
        collisions = read_link_collisions(self.urdf_path, self.spec.ignored_collision_links)
        frame_names = set(self.chain.get_frame_names(exclude_fixed=False))
        self.collision_links = [link for link in collisions if link in frame_names]
        self._link_meshes = {link: collisions[link].merged() for link in self.collision_links}
        self._frame_indices = self.chain.get_frame_indices(*self.collision_links)
        self._palm_frame_index = self.chain.get_frame_indices(self.spec.palm_link)
        areas = np.array([self._link_meshes[link].area for link in self.collision_links])
        # Fingers carry the contacts: the palm group (with ShadowHand's forearm) gets no more points.
        is_palm = np.array([self.spec.finger_label(link) == 0 for link in self.collision_links])
        palm_area, finger_area = areas[is_palm].sum(), areas[~is_palm].sum()
        if palm_area > finger_area > 0:
            areas = np.where(is_palm, areas * finger_area / palm_area, areas)
        counts = np.maximum(_MIN_POINTS_PER_LINK, np.round(areas / areas.sum() * n_points)).astype(int)
        points, normals, link_index = [], [], []
        for i, link in enumerate(self.collision_links):
            sampled, faces = trimesh.sample.sample_surface(self._link_meshes[link], counts[i], seed=seed + i)
            points.append(sampled)
            normals.append(self._link_meshes[link].face_normals[faces])
            link_index.append(np.full(len(sampled), i))
        as_tensor = dict(device=self.device, dtype=self.dtype)
        self.surface_points_local = torch.as_tensor(np.concatenate(points), **as_tensor)
        self.surface_normals_local = torch.as_tensor(np.concatenate(normals), **as_tensor)
        self.surface_link_index = torch.as_tensor(np.concatenate(link_index), device=self.device)
        link_labels = torch.tensor([self.spec.finger_label(link) for link in self.collision_links])
        self.surface_finger_labels = link_labels[self.surface_link_index.cpu()].to(self.device)
        self.pad_indices = {'flexion': self._pad_points(self.spec.closing_sign).nonzero().squeeze(1)}
        if 'scissor' in self.spec.grasp_modes:
            self.pad_indices['scissor'] = self._pad_points(self.spec.scissor_sign).nonzero().squeeze(1)
        self._link_sdf_grids = None

    @property
    def _link_sdf(self) -> SdfGrids:
        """Signed distance grid of every link in its own frame, built on first use (about 1 s)."""
        if self._link_sdf_grids is None:
            meshes = [self._link_meshes[link] for link in self.collision_links]
            self._link_sdf_grids = SdfGrids.from_meshes(meshes, _SDF_GRID_SIZE, _SDF_MARGIN_M, self.device,
                                                        self.dtype)
        return self._link_sdf_grids

    def _pad_points(self, closing_sign) -> torch.Tensor:
        """Finger points whose normal faces the way the link moves when its nearest closing joint closes.

        ``closing_sign(joint)`` says which joints close (non-zero) and which way: HandSpec.closing_sign for
        flexion pads, so links moved only by a spread joint (finger bases on their knuckles) get none, as
        moving sideways is not closing; HandSpec.scissor_sign for scissor pads, the fingers' facing flanks.
        """
        zero = torch.zeros(1, 6 + self.dof, device=self.device, dtype=self.dtype)
        cloud = self.surface_cloud(zero)
        points, normals = cloud.points[0], cloud.normals[0]
        is_pad = torch.zeros(len(points), dtype=torch.bool, device=self.device)
        for i, link in enumerate(self.collision_links):
            joint_frame = self._closing_joint_frame(link, closing_sign)
            if joint_frame is None or self.spec.finger_label(link) == 0:
                continue
            selected = self.surface_link_index == i
            joint_transform = self.chain.forward_kinematics(zero, frame_indices=self.chain.get_frame_indices(
                joint_frame.name))[joint_frame.name].get_matrix()[0]
            axis = joint_transform[:3, :3] @ torch.as_tensor(joint_frame.joint.axis, dtype=self.dtype,
                                                             device=self.device)
            axis = axis * closing_sign(joint_frame.joint.name)      # the closing direction
            lever = points[selected] - joint_transform[:3, 3]
            motion = torch.cross(axis.expand_as(lever), lever, dim=-1)
            speed = motion.norm(dim=-1).clamp(min=1e-9)
            facing = (motion * normals[selected]).sum(-1) / speed
            is_pad[selected] = facing > _PAD_NORMAL_COS
        return is_pad

    def _closing_joint_frame(self, link: str, closing_sign):
        """Return the frame of the nearest joint with a non-zero ``closing_sign`` at or above ``link``."""
        path = self.chain.find_frame(link)
        frames_by_child = {}

        def collect(frame, parent=None):
            frames_by_child[frame.name] = (frame, parent)
            for child in frame.children:
                collect(child, frame)
        collect(self.chain._root)
        frame, parent = frames_by_child[path.name]
        while frame is not None:
            name = frame.joint.name
            is_hand_joint = frame.joint.joint_type != 'fixed' and name in self.joint_names
            if is_hand_joint and closing_sign(name):
                return frame
            frame, parent = (frames_by_child[parent.name] if parent is not None else (None, None))
        return None


def _build_chain(urdf_path) -> pk.Chain:
    """Parse a URDF with pytorch-kinematics, without its stderr notes on Gazebo/transmission tags."""
    from pytorch_kinematics.urdf_parser_py.xml_reflection import core
    report, core.on_error = core.on_error, (lambda message: None)
    try:
        return pk.build_chain_from_urdf(urdf_path.read_bytes())
    finally:
        core.on_error = report


def _signed_distance(queries: torch.Tensor, surface: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
    """Signed distance of queries (B, M, 3) to a sampled surface (B|1, N, 3) with outward normals."""
    if surface.shape[0] != queries.shape[0]:
        surface = surface.expand(queries.shape[0], -1, -1)
        normals = normals.expand(queries.shape[0], -1, -1)
    distance = torch.cdist(queries, surface)                                        # (B, M, N)
    nearest = distance.argmin(dim=-1)                                               # (B, M)
    nearest_points = torch.gather(surface, 1, nearest.unsqueeze(-1).expand(-1, -1, 3))
    nearest_normals = torch.gather(normals, 1, nearest.unsqueeze(-1).expand(-1, -1, 3))
    offset = queries - nearest_points
    sign = torch.sign((offset * nearest_normals).sum(-1))
    sign = torch.where(sign == 0, torch.ones_like(sign), sign)
    return sign * offset.norm(dim=-1)
