"""Functional Discriminator: aligned distance, contact regions, the task and paper rules, edge cases."""
import numpy as np
import pytest
import trimesh

from dexgrasp_hands.objects import sample_object_cloud
from dexgrasp_selector.selection import (aligned_distance_dense, chamfer_distance_m2, contact_regions,
                                         FACING_COS, hold_part_cloud, select_functional_grasp,
                                         select_task_grasp, SelectionConfig, SelectionError)


@pytest.fixture(scope='module')
def sphere_cloud():
    return sample_object_cloud(trimesh.creation.icosphere(subdivisions=3, radius=0.05), 1024, seed=0)


def _patch_hand(centre, normal, n=64, lift_m=0.002, radius_m=0.015):
    """Return a flat hand patch hovering ``lift_m`` over the surface point ``centre``."""
    rng = np.random.default_rng(0)
    tangent = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    tangent /= np.linalg.norm(tangent)
    bitangent = np.cross(normal, tangent)
    offsets = rng.uniform(-radius_m, radius_m, size=(n, 2))
    return centre + lift_m * normal + offsets[:, :1] * tangent + offsets[:, 1:] * bitangent


def test_aligned_distance_favours_points_along_the_normal():
    point = np.zeros((1, 3))
    normal = np.array([[0.0, 0.0, 1.0]])
    along = aligned_distance_dense(point, normal, np.array([[[0.0, 0.0, 0.005]]]))
    beside = aligned_distance_dense(point, normal, np.array([[[0.005, 0.0, 0.0]]]))
    assert along.item() == pytest.approx(0.005, rel=1e-5)
    assert beside.item() == pytest.approx(0.005 * np.e, rel=1e-5)
    # The KD-tree contact masks count exactly the points the dense rule counts.
    config = SelectionConfig(contact_threshold_m=0.006)
    assert contact_regions(point, normal, np.array([[[0.0, 0.0, 0.005]]]), config)[0, 0]
    assert not contact_regions(point, normal, np.array([[[0.005, 0.0, 0.0]]]), config)[0, 0]


def _thin_wall(thickness_m=0.004, n=400):
    """Return a mug wall seen edge-on: outer face (normal +x) at x = 0, inner face (normal -x) behind."""
    rng = np.random.default_rng(2)
    yz = rng.uniform(-0.02, 0.02, size=(n, 2))
    outer = np.column_stack([np.zeros(n), yz])
    inner = np.column_stack([np.full(n, -thickness_m), yz])
    normals = np.concatenate([np.tile([1.0, 0.0, 0.0], (n, 1)), np.tile([-1.0, 0.0, 0.0], (n, 1))])
    return np.concatenate([outer, inner]), normals


def test_a_finger_pressed_into_a_thin_wall_touches_its_outer_face_only():
    points, normals = _thin_wall()
    # The refinement's squeeze: the pad's rim 0.5 mm into the wall, its middle 3 mm.
    pad = np.concatenate([_patch_hand(np.array([-depth, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), lift_m=0.0,
                                      radius_m=0.005) for depth in (0.0005, 0.003)])
    pad_normals = np.tile([-1.0, 0.0, 0.0], (len(pad), 1))       # the skin faces the outer face
    inner = normals[:, 0] < 0
    aligned_only = contact_regions(points, normals, pad[None], SelectionConfig())[0]
    facing = contact_regions(points, normals, pad[None], SelectionConfig(facing_cos=FACING_COS),
                             pad_normals[None])[0]
    assert aligned_only[inner].any()               # 1 mm behind the inner face: e^2 mm < 10 mm
    assert facing[~inner].sum() > 5 and not facing[inner].any()
    off = contact_regions(points, normals, pad[None], SelectionConfig(facing_cos=1.0), pad_normals[None])[0]
    np.testing.assert_array_equal(off, aligned_only)            # facing_cos 1: the test is off


def test_a_finger_facing_a_free_part_still_blocks_it():
    from dexgrasp_selector.selection import free_points_touched
    points, normals = _thin_wall()
    inner = normals[:, 0] < 0
    # A finger in the opening, 5 mm in front of the inner face, its pad towards it.
    pad = _patch_hand(np.array([-0.004, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), lift_m=0.005, radius_m=0.005)
    pad_normals = np.tile([1.0, 0.0, 0.0], (len(pad), 1))
    touched = free_points_touched(points[inner], pad[None], 0.015, normals[inner], 1.0, pad_normals[None],
                                  FACING_COS)
    assert touched[0] > 5
    with pytest.raises(ValueError, match='facing_cos'):
        SelectionConfig(facing_cos=1.5)


def test_chamfer_is_zero_for_equal_sets_and_grows_with_offset():
    region = np.random.default_rng(1).normal(size=(50, 3))
    assert chamfer_distance_m2(region, region) == 0
    assert chamfer_distance_m2(region, region + 0.01) > chamfer_distance_m2(region, region + 0.001)


def test_contact_region_is_under_the_hand(sphere_cloud):
    top = np.array([0.0, 0.0, 0.05])
    hand = _patch_hand(top, np.array([0.0, 0.0, 1.0]))[None]
    mask = contact_regions(sphere_cloud.points, sphere_cloud.normals, hand, SelectionConfig())[0]
    assert mask.sum() > 5
    assert (sphere_cloud.points[mask][:, 2] > 0.04).all()


def test_the_grasp_on_the_affordance_region_wins(sphere_cloud):
    scores = (sphere_cloud.points[:, 0] > 0.03).astype(np.float32)        # the +x cap is the affordance
    on_cap = _patch_hand(np.array([0.05, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    opposite = _patch_hand(np.array([-0.05, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))
    selection = select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, scores, 0.5,
                                        np.stack([opposite, on_cap]))
    assert selection.best == 1
    assert selection.chamfer_m2[1] < selection.chamfer_m2[0]
    assert list(selection.order) == [1, 0]


def test_edge_cases_say_why(sphere_cloud):
    scores = np.zeros(len(sphere_cloud.points), dtype=np.float32)
    hand = _patch_hand(np.array([0.05, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))[None]
    with pytest.raises(SelectionError, match=r'affordance region is empty.*highest score 0.00'):
        select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, scores, 0.5, hand)
    scores[:] = 1.0
    with pytest.raises(SelectionError, match='no physically valid grasp'):
        select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, scores, 0.5, np.zeros((0, 64, 3)))
    far = hand + 1.0
    with pytest.raises(SelectionError, match='none of the 1 valid grasps touches the object'):
        select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, scores, 0.5, far)


def _task_fixture(sphere_cloud):
    points = sphere_cloud.points
    hold = (points[:, 0] < 0.0).astype(np.float32)           # the -x half is the handle/body to hold
    free = (points[:, 2] > 0.035).astype(np.float32)         # the top cap is the spout to keep free
    on_hold = _patch_hand(np.array([-0.05, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), radius_m=0.01)
    on_free = _patch_hand(np.array([0.0, 0.0, 0.05]), np.array([0.0, 0.0, 1.0]), radius_m=0.01)
    near_free = _patch_hand(np.array([-0.03, 0.0, 0.04]), np.array([-0.6, 0.0, 0.8]), radius_m=0.01)
    return hold, free, on_hold, on_free, near_free


def test_task_rule_holds_the_hold_part_and_keeps_the_free_part_free(sphere_cloud):
    hold, free, on_hold, on_free, near_free = _task_fixture(sphere_cloud)
    hands = np.stack([on_free, near_free, on_hold])
    selection = select_task_grasp(sphere_cloud.points, sphere_cloud.normals, hold, free, 0.5, hands)
    assert selection.mode == 'task' and selection.best == 2
    assert selection.keeps_free and selection.feasible == 1
    assert selection.free_touched[2] == 0 and selection.free_touched[0] > 0 and selection.free_touched[1] > 0
    assert selection.hold_contacts[2] == selection.contact_points[2] > 0
    # The paper's rule on the text's own region (the spout) puts the hand on it.
    paper = select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, free, 0.5, hands)
    assert paper.best == 0


def test_task_rule_says_when_no_candidate_keeps_the_free_part_free(sphere_cloud):
    hold, free, _, on_free, near_free = _task_fixture(sphere_cloud)
    selection = select_task_grasp(sphere_cloud.points, sphere_cloud.normals, hold, free, 0.5,
                                  np.stack([on_free, near_free]))
    assert not selection.keeps_free and selection.feasible == 0
    best = selection.best  # the compromise blocks fewer free points
    assert selection.free_touched[best] == selection.free_touched.min()


def test_a_grasp_holds_only_when_enough_of_its_contact_is_on_the_hold_part(sphere_cloud):
    points, normals = sphere_cloud.points, sphere_cloud.normals
    hold = (points[:, 0] < -0.035).astype(np.float32)          # a small handle cap
    free = (points[:, 0] > 0.045).astype(np.float32)
    side = np.array([-0.5, 1.0, 0.0]) / np.linalg.norm([-0.5, 1.0, 0.0])
    straddles = _patch_hand(0.05 * side, side, radius_m=0.03)    # a palm beside the handle, a finger on it
    cap = np.array([-1.0, 0.0, 0.55]) / np.linalg.norm([-1.0, 0.0, 0.55])
    on_handle = _patch_hand(0.05 * cap, cap, radius_m=0.005)
    hands = np.stack([straddles, on_handle])
    one_point = select_task_grasp(points, normals, hold, free, 0.5, hands)   # default: one point is enough
    most = select_task_grasp(points, normals, hold, free, 0.5, hands, SelectionConfig(min_hold_fraction=0.5))
    assert 0 < one_point.hold_contacts[0] < 0.5 * one_point.contact_points[0]
    assert one_point.feasible == 2 and list(one_point.holds) == [True, True]
    assert most.feasible == 1 and list(most.holds) == [False, True] and most.best == 1
    # Beside a grasp on the free part, the straddling one is the compromise: too little hold, nothing blocked.
    on_free = _task_fixture(sphere_cloud)[3]
    compromise = select_task_grasp(points, normals, hold, free, 0.5, np.stack([on_free, straddles]),
                                   SelectionConfig(min_hold_fraction=0.5))
    assert compromise.feasible == 0 and compromise.best == 1 and compromise.keeps_free
    with pytest.raises(ValueError, match='min_hold_fraction 1.5'):
        SelectionConfig(min_hold_fraction=1.5)


def _shell_hand(direction, half_angle_rad, n=256, radius_m=0.052):
    """Return a hand wrapped over the sphere: 2 mm off it, within ``half_angle_rad`` of ``direction``."""
    rng = np.random.default_rng(0)
    unit = rng.normal(size=(20000, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    direction = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    return radius_m * unit[unit @ direction > np.cos(half_angle_rad)][:n]


def test_a_preferred_hold_share_ranks_grasps_mostly_on_the_hold_part_first(sphere_cloud):
    points, normals = sphere_cloud.points, sphere_cloud.normals
    hold = (points[:, 0] < -0.035).astype(np.float32)           # a small handle cap, nothing to keep free
    wraps = _shell_hand([-1.0, 0.0, 0.0], 1.2)                  # covers the cap and far beyond it
    on_cap = _shell_hand([-1.0, 0.0, 0.0], 0.3)                 # within the cap
    hands = np.stack([wraps, on_cap])
    chamfer = select_task_grasp(points, normals, hold, None, 0.5, hands)
    preferred = select_task_grasp(points, normals, hold, None, 0.5, hands,
                                  SelectionConfig(preferred_hold_fraction=0.5))
    # The symmetric Chamfer distance rewards covering the whole hold region, contact off it or not.
    assert chamfer.hold_contacts[0] < 0.5 * chamfer.contact_points[0] and chamfer.best == 0
    assert preferred.best == 1 and preferred.feasible == 2
    with pytest.raises(ValueError, match='preferred_hold_fraction -0.1'):
        SelectionConfig(preferred_hold_fraction=-0.1)


def test_only_a_small_hold_part_is_a_cloud_to_sample_grasps_on(sphere_cloud):
    points = sphere_cloud.points
    handle = points[:, 0] < -0.035

    def part(hold, free=None):
        return hold_part_cloud(points, hold.astype(np.float32), free, 0.99)
    assert np.array_equal(part(handle), points[handle])
    assert part(points[:, 0] < 0.02) is None          # most of the object: the body
    assert part(points[:, 0] < -0.0499) is None       # a few points are no part


def test_task_rule_without_free_parts_is_the_chamfer_rule_on_the_hold_region(sphere_cloud):
    hold, _, on_hold, on_free, _ = _task_fixture(sphere_cloud)
    hands = np.stack([on_free, on_hold])
    task = select_task_grasp(sphere_cloud.points, sphere_cloud.normals, hold, None, 0.5, hands)
    paper = select_functional_grasp(sphere_cloud.points, sphere_cloud.normals, hold, 0.5, hands)
    assert list(task.order) == list(paper.order) and task.best == 1 and task.keeps_free
    with pytest.raises(SelectionError, match='hold region is empty'):
        select_task_grasp(sphere_cloud.points, sphere_cloud.normals, np.zeros_like(hold), None, 0.5, hands)
    # No arg-max hold point, but some at least half as likely: the relaxed region, said so.
    relaxed = select_task_grasp(sphere_cloud.points, sphere_cloud.normals, hold * 0.6, None, 0.99, hands)
    assert relaxed.hold_relaxed and relaxed.best == 1 and relaxed.affordance_mask.sum() == (hold > 0).sum()
    assert not task.hold_relaxed


def test_unknown_selection_mode_is_refused():
    with pytest.raises(ValueError, match="selection mode 'best'"):
        SelectionConfig(mode='best')
    with pytest.raises(ValueError, match="free check 'nearby'"):
        SelectionConfig(free_check='nearby')


def test_fast_contact_regions_equal_the_dense_ones_on_sampled_grasps():
    """KD-tree masks == the K x N x M aligned-distance masks, on real sampled Allegro grasps of the mug."""
    import torch
    from dexgrasp_hands.hand_model import HandModel
    from dexgrasp_hands.objects import estimate_normals
    from dexgrasp_sampler.sampler import GraspSampler
    from dexgrasp_selector.graph import example_cloud_path
    points = np.load(example_cloud_path())['points'].astype(np.float64)
    normals = estimate_normals(points)
    grasps = GraspSampler(device='cpu').sample(points, 'allegro', 8, seed=3).grasps
    model = HandModel('allegro', n_surface_points=512)
    with torch.no_grad():
        hands = model.surface_cloud(model.config_from_grasp_set(grasps)).points.numpy()
    config = SelectionConfig()
    dense = aligned_distance_dense(points, normals, hands, config.aligned_gamma) < config.contact_threshold_m
    fast = contact_regions(points, normals, hands, config)
    assert dense.any(axis=1).sum() >= 4
    np.testing.assert_array_equal(fast, dense)


class _Verdict:
    """A Grasp message stand-in with only the field best_first reads."""

    def __init__(self, index, valid):
        self.index = index
        self.quality = type('Quality', (), {'physics_valid': valid})()


def test_best_first_stops_at_the_first_valid_batch_and_agrees_with_all_when_the_top_is_valid(sphere_cloud):
    from dexgrasp_selector.planner import best_first
    hold, free, on_hold, on_free, near_free = _task_fixture(sphere_cloud)
    hands = np.stack([on_free, near_free, on_hold, on_hold + [0.0, 0.002, 0.0]])
    ranked = select_task_grasp(sphere_cloud.points, sphere_cloud.normals, hold, free, 0.5, hands).order
    calls = []

    def validate(batch):           # every candidate is valid: physics only confirms the ranking
        calls.append(list(batch))
        return [_Verdict(i, True) for i in batch]

    checked = best_first(ranked, validate, batch=2, k=1, max_validated=64)
    assert len(calls) == 1 and [v.index for v in checked] == list(ranked[:2])
    # 'all': validate everything, then rank the valid ones: the same first choice.
    everything = select_task_grasp(sphere_cloud.points, sphere_cloud.normals, hold, free, 0.5, hands)
    assert checked[0].index == everything.best == ranked[0]


def test_best_first_goes_on_until_k_are_valid_and_respects_the_cap():
    from dexgrasp_selector.planner import best_first
    valid = {5, 7}
    calls = []

    def validate(batch):
        calls.append(list(batch))
        return [_Verdict(i, i in valid) for i in batch]

    checked = best_first(range(10), validate, batch=3, k=2, max_validated=64)
    assert calls == [[0, 1, 2], [3, 4, 5], [6, 7, 8]] and len(checked) == 9
    calls.clear()
    assert len(best_first(range(10), validate, batch=3, k=5, max_validated=4)) == 4 and calls[-1] == [3]


def test_after_physics_a_grasp_keeps_the_task_only_with_most_facing_contact_on_hold_parts(sphere_cloud):
    from dexgrasp_selector.selection import keeps_task_when_refined
    hold, free, _, _, _ = _task_fixture(sphere_cloud)
    on_hold = _patch_hand(np.array([-0.05, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), n=80, radius_m=0.01)
    on_free = _patch_hand(np.array([0.0, 0.0, 0.05]), np.array([0.0, 0.0, 1.0]), n=80, radius_m=0.01)
    off_hold = _patch_hand(np.array([0.05, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), radius_m=0.01)
    mostly_off = np.concatenate([on_hold[:16], off_hold])       # one finger on the handle, the palm elsewhere
    hands = np.stack([on_hold, mostly_off, on_free])
    skin = np.stack([np.tile([1.0, 0.0, 0.0], (80, 1)),          # outward hand normals, facing the surface
                     np.concatenate([np.tile([1.0, 0.0, 0.0], (16, 1)), np.tile([-1.0, 0.0, 0.0], (64, 1))]),
                     np.tile([0.0, 0.0, -1.0], (80, 1))])
    args = (sphere_cloud.points, sphere_cloud.normals, hold, free, 0.5)
    loose = select_task_grasp(*args, hands)
    assert loose.holds[1] and loose.free_touched[1] == 0  # the ranking's rule: one point held is enough
    assert keeps_task_when_refined(*args, hands, skin).tolist() == [True, False, False]
    # The same hand on the handle with its skin turned away (pressed through a wall) touches nothing there.
    assert not keeps_task_when_refined(*args, hands[:1], -skin[:1])[0]


def test_best_first_with_the_recheck_counts_only_grasps_that_keep_the_task_and_looks_so_far_past():
    from dexgrasp_selector.planner import best_first
    valid, keeping = {2, 4, 9}, {9}
    calls = []

    def validate(batch):
        calls.append(list(batch))
        return [_Verdict(i, i in valid) for i in batch]

    def keeps_task(grasps):
        return np.array([g.index in keeping for g in grasps])
    checked = best_first(range(12), validate, batch=3, k=1, max_validated=64, keeps_task=keeps_task,
                         look_past=7)
    assert calls == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11]] and len(checked) == 12
    calls.clear()           # the first valid grasp (2) is in the first batch: look 3 past it, then stop
    best_first(range(12), validate, batch=3, k=1, max_validated=64, keeps_task=keeps_task, look_past=3)
    assert calls == [[0, 1, 2], [3, 4, 5]]
    calls.clear()
    best_first(range(12), validate, batch=3, k=1, max_validated=64, keeps_task=keeps_task, look_past=0)
    assert calls == [[0, 1, 2]]


def test_on_a_single_view_the_unseen_side_of_a_free_part_is_kept_free(sphere_cloud):
    camera = np.array([0.0, 0.5, 0.0])
    seen = sphere_cloud.points[:, 1] > 0.002                     # the camera on +y sees the near half
    points, normals = sphere_cloud.points[seen], sphere_cloud.normals[seen]
    hold = (points[:, 0] < 0.0).astype(np.float32)
    free = (points[:, 2] > 0.035).astype(np.float32)              # the top cap, its far half unseen
    on_hold = _patch_hand(np.array([-0.05, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), radius_m=0.01)
    back_cap = np.array([0.0, -0.6, 0.8])
    behind = np.concatenate([on_hold, _patch_hand(0.05 * back_cap, back_cap, radius_m=0.01)])
    hands = np.stack([behind, np.concatenate([on_hold, on_hold])])
    seen_only = select_task_grasp(points, normals, hold, free, 0.5, hands)
    guessed = select_task_grasp(points, normals, hold, free, 0.5, hands, viewpoint=camera)
    assert list(seen_only.free_touched) == [0, 0] and seen_only.unseen_free == 0
    assert guessed.free_touched[0] > 0 and guessed.free_touched[1] == 0 and guessed.unseen_free > 0
    assert guessed.best == 1 and guessed.feasible == 1
    # The guess forbids, it never holds: the hold contacts are those on the seen cloud.
    assert list(guessed.hold_contacts) == list(seen_only.hold_contacts)
    with pytest.raises(SelectionError, match='single view: the viewpoint lies at the cloud'):
        select_task_grasp(points, normals, hold, free, 0.5, hands, viewpoint=points.mean(axis=0))


def test_grasps_that_also_keep_the_maybe_free_parts_free_come_first(sphere_cloud):
    points, normals = sphere_cloud.points, sphere_cloud.normals
    hold, _, on_hold, _, _ = _task_fixture(sphere_cloud)
    # The upper -x quarter is held by its arg-max but a free label is a close second (score 0.5).
    maybe = ((points[:, 0] < 0.0) & (points[:, 2] > 0.02)).astype(np.float32) * 0.5
    upper = _patch_hand(0.05 * np.array([-0.6, 0.0, 0.8]), np.array([-0.6, 0.0, 0.8]), radius_m=0.01)
    hands = np.stack([np.concatenate([on_hold, upper]), np.concatenate([on_hold, on_hold])])
    sure_only = select_task_grasp(points, normals, hold, maybe, 0.99, hands,
                                  SelectionConfig(free_threshold=1.0))
    graded = select_task_grasp(points, normals, hold, maybe, 0.99, hands)
    assert sure_only.best == 0 and sure_only.feasible == 2       # covers more of the hold region
    assert list(graded.keeps_maybe_free) == [False, True] and graded.best == 1 and graded.feasible == 2
    # When the maybe-free parts leave nothing to hold, the surely free ones decide alone.
    everywhere = np.full(len(points), 0.5, dtype=np.float32)
    fallback = select_task_grasp(points, normals, hold, everywhere, 0.99, hands)
    assert not fallback.keeps_maybe_free.any() and fallback.best == 0
    with pytest.raises(ValueError, match='free_threshold'):
        SelectionConfig(free_threshold=0.0)


def test_the_plan_message_tells_a_task_without_free_parts_from_a_cloud_with_none_found(sphere_cloud):
    from dexgrasp_selector.planner import _free_note
    hold, _, on_hold, _, _ = _task_fixture(sphere_cloud)
    nothing_free = select_task_grasp(sphere_cloud.points, sphere_cloud.normals, hold, None, 0.5,
                                     np.stack([on_hold]))
    assert _free_note(nothing_free, False) == '; the task keeps nothing free'
    assert 'no point of the cloud has a free label as its most likely label' in _free_note(nothing_free, True)
