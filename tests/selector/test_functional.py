"""The functional benchmark: its judge, objects and summaries (geometry); one real case, hold sampling."""
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
import trimesh

from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_affordance.segmenter import TaskSegmentation
from dexgrasp_affordance.tasks import load_task_table
from dexgrasp_hands.objects import estimate_normals, NORMAL_ORIENTATIONS
from dexgrasp_selector.functional import (Ablation, afforded_tasks, judge, Judgement, paired_comparison,
                                          PosedHands, procedural_object, real_object, summarize,
                                          task_dependence)
from dexgrasp_selector.selection import free_points_touched


@pytest.fixture(scope='module')
def mug():
    return procedural_object('mug', 0)


def _pad_over(obj, label, count=40, lift_m=0.003):
    """Return a hand stand-in: points hovering over one labelled part, along its normals, facing it."""
    index = np.flatnonzero(obj.labels == SEEN_LABELS.index(label))[:count]
    return PosedHands((obj.points[index] + lift_m * obj.normals[index])[None], -obj.normals[index][None])


def test_held_out_objects_carry_labels_normals_and_their_tasks(mug):
    assert mug.points.shape == mug.normals.shape and len(mug.labels) == len(mug.points)
    np.testing.assert_allclose(np.linalg.norm(mug.normals, axis=1), 1.0, atol=1e-4)
    tasks = {task.name for task in afforded_tasks(mug, load_task_table())}
    assert {'pour', 'drink', 'hand_over', 'hold_by_handle'} <= tasks and not {'cut', 'open', 'press'} & tasks
    turned = mug.rotated(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    np.testing.assert_allclose(turned.points[:, 0], -mug.points[:, 1], atol=1e-6)


def test_the_judge_wants_hold_contact_and_free_parts_untouched(mug):
    tasks = load_task_table()
    on_handle, on_rim = _pad_over(mug, 'grasp'), _pad_over(mug, 'pourable')
    pour = judge(mug, tasks['pour'], PosedHands.stack([on_handle[0], on_rim[0]]), np.array([True, True]))
    assert pour[0].success and pour[0].hold_contacts > 0 and pour[0].free_contacts == 0
    assert not pour[1].success and pour[1].free_contacts > 0
    handed = judge(mug, tasks['hand_over'], on_handle, np.array([True]))[0]
    assert not handed.success and handed.free_contacts > 0       # the receiver's handle is taken
    assert not judge(mug, tasks['pour'], on_handle, np.array([False]))[0].success   # invalid
    # A finger on the outer wall does not touch the inner wall 4 mm behind it (aligned distance).
    on_wall = judge(mug, tasks['pour'], _pad_over(mug, 'wrap_grasp'), np.array([True]))[0]
    assert on_wall.success, on_wall


def test_a_finger_pressed_into_the_mug_wall_does_not_touch_its_inside(mug):
    """The refinement presses about 3 mm: by aligned distance alone the inside 1 mm away was touched."""
    pour = load_task_table()['pour']
    rim, pressed = _pad_over(mug, 'wrap_grasp', count=200, lift_m=0.0005), \
        _pad_over(mug, 'wrap_grasp', count=200, lift_m=-0.003)
    finger = PosedHands(np.concatenate([rim.points, pressed.points], axis=1),
                        np.concatenate([rim.normals, pressed.normals], axis=1))
    assert judge(mug, pour, finger, np.array([True]))[0].success
    old = judge(mug, pour, finger, np.array([True]), facing=False)[0]
    assert not old.success and old.free_contacts > 0


def test_summaries_average_hands_and_count_task_dependent_choices():
    row = lambda hand, task, ok, chosen: {  # noqa: E731
        'object': 'o', 'hand': hand, 'view': 'full', 'task': task, 'achievable': None,
        'success': {'task': ok, 'paper': False}, 'chosen': {'task': chosen, 'paper': 3},
        'validated': {'task': 8, 'paper': 8}}
    rows = [row('allegro', 'pour', True, 1), row('allegro', 'hand_over', False, 2),
            row('barrett', 'pour', True, 5), row('barrett', 'hand_over', True, 6)]
    table = summarize(rows, hands=('allegro', 'barrett'))
    assert table[('full', 'allegro')]['task'] == 50.0 and table[('full', 'mean')]['task'] == 75.0
    assert table[('full', 'mean')]['paper'] == 0.0
    dependence = task_dependence(rows, load_task_table())
    assert dependence[('full', 'task')] == (100.0, 2) and dependence[('full', 'paper')] == (0.0, 2)
    assert not Judgement(True, 10, 4, 0).success and Judgement(True, 10, 5, 0).success


def test_paired_comparison_counts_the_cases_that_changed():
    row = lambda task, ok: {'object': 'o', 'hand': 'allegro', 'view': 'full', 'task': task,  # noqa: E731
                            'success': {'task': ok}}
    now = [row('pour', True), row('drink', True), row('fill', False), row('cut', True)]
    before = [row('pour', False), row('drink', True), row('fill', True)]   # 'cut' not run before
    entry = paired_comparison(now, before)['full']
    assert (entry['cases'], entry['gained'], entry['lost']) == (3, 1, 1) and entry['p'] == 1.0
    assert entry['now'] == pytest.approx(200 / 3) and 'single' not in paired_comparison(now, before)
    # Against a run from before the facing test, this run's old-judge verdicts are paired with it.
    for r, old in zip(now, (False, True, True, True)):
        r['success_old_judge'] = {'task': old}
    entry = paired_comparison(now, before)['full']
    assert (entry['gained'], entry['lost']) == (0, 0) and entry['now'] == pytest.approx(200 / 3)
    assert paired_comparison(now, now)['full']['now'] == 75.0    # same judge: the current verdicts


def test_paired_comparison_counts_clusters_of_cases_that_share_candidates():
    row = lambda obj, hand, task, ok: {'object': obj, 'hand': hand, 'view': 'full',  # noqa: E731
                                       'task': task, 'success': {'task': ok}}
    before = [row('mug', 'allegro', t, False) for t in ('pour', 'drink', 'fill')] + \
        [row('mug', 'barrett', 'pour', True), row('knife', 'allegro', 'cut', True)]
    now = [row('mug', 'allegro', t, True) for t in ('pour', 'drink', 'fill')] + \
        [row('mug', 'barrett', 'pour', False), row('knife', 'allegro', 'cut', True)]
    entry = paired_comparison(now, before)['full']
    assert (entry['gained'], entry['lost']) == (3, 1)                   # four cases changed ...
    assert (entry['clusters'], entry['clusters_better'], entry['clusters_worse']) == (3, 1, 1)   # ... in two
    assert entry['cluster_p'] == 1.0 and entry['p'] == pytest.approx(0.625)


def test_a_held_out_ycb_scan_is_a_benchmark_object():
    cup = real_object('ycb+065-j_cups')
    assert cup.name == 'ycb+065-j_cups' and cup.points.shape == cup.normals.shape
    assert abs(cup.points.mean(axis=0)).max() < 1e-3                    # centred on its samples
    assert 'pour' in {task.name for task in afforded_tasks(cup, load_task_table())}


def _free_mask(obj, task):
    return np.isin(obj.labels, [SEEN_LABELS.index(label) for label in task.free])


def test_free_space_normals_face_out_of_a_thin_walled_mug(mug):
    """The inner wall faces the cavity: away-from-the-centroid gets it backwards, the free-space test not."""
    cloud = mug.points[np.random.default_rng(0).choice(len(mug.points), 2048, replace=False)]
    truth = mug.normals[cKDTree(mug.points).query(cloud)[1]]
    agree = {orientation: ((estimate_normals(cloud, orientation=orientation) * truth).sum(axis=1) > 0).mean()
             for orientation in NORMAL_ORIENTATIONS}
    assert agree['free_space'] > 0.85 and agree['centroid'] < 0.7, agree
    camera = np.array([0.0, 0.0, 0.5])
    towards = estimate_normals(cloud, viewpoint=camera)
    assert ((towards * (camera - cloud)).sum(axis=1) >= 0).all()
    with pytest.raises(ValueError, match='normal orientation'):
        estimate_normals(cloud, orientation='inward')


def test_a_body_grasp_keeps_the_inside_free_by_aligned_distance(mug):
    """A pad on the outer wall is 4 mm from the inner wall: plain distance blocks "pour", aligned not."""
    free = _free_mask(mug, load_task_table()['pour'])
    rim = mug.points[mug.labels == SEEN_LABELS.index('pourable')]
    wall = np.flatnonzero((mug.labels == SEEN_LABELS.index('wrap_grasp'))
                          & (cKDTree(rim).query(mug.points)[0] > 0.02))[:40]   # mid-wall, away from the rim
    on_wall, on_rim = mug.points[wall] + 0.003 * mug.normals[wall], _pad_over(mug, 'pourable').points[0]
    hands = np.stack([on_wall, on_rim])
    aligned = free_points_touched(mug.points[free], hands, 0.015, mug.normals[free])
    plain = free_points_touched(mug.points[free], hands, 0.015)
    assert aligned[0] == 0 < plain[0]
    assert aligned[1] > 0 and plain[1] > 0


def test_the_oracle_ablation_gives_the_true_parts_and_unknown_choices_are_refused(mug):
    task = load_task_table()['pour']
    model = TaskSegmentation(None, None, np.zeros(len(mug.points)), np.zeros(len(mug.points)),
                             np.zeros(len(mug.points)), 0.5)
    oracle = Ablation(segmentation='oracle').segmentation_of(model, task, mug.labels)
    np.testing.assert_array_equal(oracle.free > 0.5, _free_mask(mug, task))
    assert (oracle.hold > 0.5).any() and not ((oracle.hold > 0.5) & (oracle.free > 0.5)).any()
    assert Ablation().segmentation_of(model, task, mug.labels) is model
    with pytest.raises(ValueError, match='normals'):
        Ablation(normals='guessed')
    with pytest.raises(ValueError, match='min_hold_fraction'):
        Ablation(min_hold_fraction=-0.1)
    with pytest.raises(ValueError, match='free_margin_m'):
        Ablation(free_margin_m=-0.01)
    assert Ablation(free_margin_m=0.025).selection_config().free_margin_m == 0.025


def test_a_kettle_body_is_held_for_pour_and_its_spout_kept_free():
    """The outside of a closed vessel is its wall (wrap_grasp), not `contain`: "pour" may hold it."""
    kettle = procedural_object('kettle', 0)
    labels = {SEEN_LABELS[i] for i in np.unique(kettle.labels)}
    assert {'wrap_grasp', 'pourable', 'grasp', 'openable'} <= labels and 'contain' not in labels
    tasks = {task.name: task for task in afforded_tasks(kettle, load_task_table())}
    assert 'pour' in tasks and 'scoop' not in tasks            # nothing to scoop with on a closed kettle
    wall = np.flatnonzero(kettle.labels == SEEN_LABELS.index('wrap_grasp'))
    spout = kettle.points[kettle.labels == SEEN_LABELS.index('pourable')]
    away = wall[cKDTree(spout).query(kettle.points[wall])[0] > 0.04][:40]    # wall points away from the spout
    pad = PosedHands((kettle.points[away] + 0.003 * kettle.normals[away])[None], -kettle.normals[away][None])
    on_body = judge(kettle, tasks['pour'], pad, np.array([True]))[0]
    assert on_body.success and on_body.free_contacts == 0


def test_the_single_view_example_is_one_camera_view_of_the_shipped_mug_and_regenerates(tmp_path):
    import importlib.util
    from dexgrasp_selector.graph import example_cloud_path
    script = Path(__file__).resolve().parents[2] / 'scripts' / 'make_example_inputs.py'
    spec = importlib.util.spec_from_file_location('make_example_inputs', script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.write_single_view(tmp_path / 'view.npz')
    shipped = np.load(example_cloud_path().parent / 'mug_single_view.npz')
    fresh = np.load(tmp_path / 'view.npz')
    # Regenerated: the same view up to the ray caster's float rounding (a pixel at a limit may flip).
    assert abs(len(fresh['points']) - len(shipped['points'])) <= 0.01 * len(shipped['points'])
    distance, nearest = cKDTree(fresh['points']).query(shipped['points'])
    assert np.median(distance) < 1e-5 and np.quantile(distance, 0.99) < 1e-3
    assert (fresh['part_labels'][nearest] == shipped['part_labels']).mean() > 0.99
    # In the camera's optical frame: every point in front of the camera; back in the mug's frame, every
    # point lies on the shipped mug's surface (its 2048 points are a few mm apart).
    assert (shipped['points'][:, 2] > 0.2).all()
    pose = shipped['camera_pose']
    in_mug = shipped['points'] @ pose[:3, :3].T + pose[:3, 3]
    mug = np.load(example_cloud_path())['points']
    assert np.median(cKDTree(mug).query(in_mug)[0]) < 0.004


def test_the_examples_carry_the_true_mesh_in_their_clouds_frame():
    """run_graph checks a plan on the real object (issue 26): the mesh must lie under the cloud."""
    from dexgrasp_selector.graph import example_cloud_path
    for name, noise_m in (('mug.npz', 0.001), ('mug_single_view.npz', 0.003)):
        example = np.load(example_cloud_path().parent / name)
        mesh = trimesh.Trimesh(example['mesh_vertices'], example['mesh_faces'], process=False)
        surface, _ = trimesh.sample.sample_surface(mesh, 100000, seed=0)
        distance = cKDTree(surface).query(example['points'])[0]
        assert np.median(distance) < noise_m, (name, np.median(distance))


def test_the_benchmark_command_takes_the_samplers_guidance_and_a_run_to_compare_with():
    from dexgrasp_selector.functional_cli import guidance_flags, parse_args
    plain = parse_args(['--objects', 'mug'])
    assert plain.guidance_config.mode == 'none' and guidance_flags(plain) == '' and plain.against is None
    guided = parse_args(['--guidance', 'guided+refine', '--guidance-steps', '2', '--against', 'out/before'])
    assert guided.guidance_config.mode == 'guided+refine' and guided.guidance_config.last_steps == 2
    assert ' --guidance guided+refine --guidance-steps 2 ' in guidance_flags(guided) + ' '
    assert str(guided.against) == 'out/before'
    with pytest.raises(SystemExit):
        parse_args(['--guidance', 'refine', '--guidance-scale', '-1'])
    # The refined-grasp check is on by default, as in the planner; the flag brings back the runs before it.
    from dexgrasp_selector.planner import PlanSettings
    assert plain.recheck_refined == PlanSettings.recheck_refined and plain.recheck_look_past == 0
    before = parse_args(['--no-recheck-refined', '--recheck-look-past', '8'])
    assert not before.recheck_refined and before.recheck_look_past == 8


def test_hold_sampling_samples_a_share_of_a_tasks_candidates_on_its_small_hold_part(mug):
    """One real case (sampler, network, physics) with the true parts: a handle task gets part grasps."""
    from dexgrasp_selector.functional import CLOUD_POINTS, FunctionalBenchmark
    bench = FunctionalBenchmark(workers=1, best_first_candidates=16, max_validated=8,
                                ablation=Ablation(segmentation='oracle'), hold_sampling=0.5)
    calls = []
    sample = bench.sampler.sample
    bench.sampler.sample = lambda points, hand, count, **options: calls.append((len(points), count)) or \
        sample(points, hand, count, **options)
    try:
        results = bench.run_case(mug, 'ezgripper', 'full', case_seed=0)
    finally:
        bench.close()
    handle = int((mug.labels == SEEN_LABELS.index('grasp')).sum()) / len(mug.labels)
    assert calls[0] == (CLOUD_POINTS, 16)                   # the whole cloud: every task's candidates
    assert 0 < handle < 0.4 and any(count == 8 and 32 <= n < 0.4 * CLOUD_POINTS for n, count in calls[1:])
    assert {r.task for r in results} >= {'hold_by_handle', 'pour'}
    assert all(set(r.success) == {'task', 'paper'} for r in results)    # every task judged, both rules
    with pytest.raises(ValueError, match='hold_sampling 1.0'):
        FunctionalBenchmark.__init__(object.__new__(FunctionalBenchmark), hold_sampling=1.0)


def test_no_generated_training_object_is_a_benchmark_instance():
    """The sampler trains on ``generated+`` objects; the functional benchmark's instances stay unseen."""
    from dexgrasp_affordance.data.grasp_objects import grasp_object
    from dexgrasp_selector.functional import procedural_object
    for family in ('mug', 'teapot', 'knife'):
        benchmark = [procedural_object(family, i).mesh for i in range(3)]
        for index in range(3):
            mesh, _ = grasp_object(family, index)
            assert all(len(mesh.vertices) != len(other.vertices)
                       or not np.allclose(mesh.vertices - mesh.vertices.mean(0),
                                          other.vertices - other.vertices.mean(0), atol=1e-4)
                       for other in benchmark)
