"""Functional benchmark: does the chosen grasp hold what the task says to hold and leave the rest free.

``evaluate_functional`` runs the planning pipeline as library calls (the nodes call the same code):
sample 64 grasps with the shipped MultiHandDiffuser -> validate them in MuJoCo -> segment the cloud for the
task text -> select (``task`` and ``paper`` rules on the same candidates), on part-labelled objects that the
affordance network never trained on: held-out procedural objects (seeds of the evaluation split) and the
held-out rule-labelled ContactDB meshes. Every object gets a random rotation; the pipeline sees a full
cloud or one depth-camera view (hidden-point removal + range noise); the judge sees the truth:

* functional success = the chosen grasp is physically valid, it touches the object, at least half of its
  contact points are on the task's hold parts, and none is on a free part. Contact points are the
  ground-truth surface points whose aligned distance (the selector's contact rule, with the mesh's true
  normals) to the densely sampled posed hand is under 1 cm, where the hand's skin faces them (outward
  normals opposed by more than 60 degrees): a finger hovering over the spout blocks it, while the inner
  wall of a 4 mm mug wall behind a finger on the outer wall is not touched. Plain distance said it was,
  and failed every mug grasp for "pour"; aligned distance alone still said so wherever the refinement had
  pressed the finger 3 mm into the wall (2 of 321 valid mug grasps could pour; with the facing test, 40).
  The report keeps that older judge's figure for the task rule beside the current one;
* achievable = some valid candidate of the N is a functional success (what a perfect selector would get);
* both rules run best-first, as the planner does by default: the rule ranks 256 candidates on the cloud
  before any physics and the first valid one in that order is chosen (validating 8 at a time, at most 64);
  ``--validate-all N`` also validates the first N and selects among the valid ones (``task_all``,
  ``paper_all``), and reports achievable;
* task-dependent = for two tasks with different hold/free parts on the same candidates, the chosen grasps
  differ.

Physics: ``mesh`` (default) validates on the true mesh, which isolates the Functional Discriminator;
``cloud`` validates on the physics node's collision model of the cloud and re-judges the chosen grasp on
the true mesh (what a robot without a mesh gets).
"""
from dataclasses import asdict, dataclass, field, replace
import json
from pathlib import Path
import time

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
import torch
import trimesh

from dexgrasp_affordance.data.procedural import make_object
from dexgrasp_affordance.data.real import face_normals_at, load_real, qualified_name, sample_real
from dexgrasp_affordance.data.shapes import labelled_union
from dexgrasp_affordance.data.views import partial_view_from
from dexgrasp_affordance.labels import SEEN_LABELS
from dexgrasp_affordance.segmenter import AffordanceSegmenter, DEFAULT_ROTATIONS, TaskSegmentation
from dexgrasp_affordance.tasks import load_task_table, Task, TASK_REGION_THRESHOLD
from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_model import HandModel
from dexgrasp_hands.hand_specs import HAND_NAMES
from dexgrasp_hands.objects import estimate_normals
from .selection import contact_regions, FACING_COS, FREE_CHECKS, hold_part_mask, HOLD_PART_MAX_SHARE, \
    HOLD_SAMPLING_SHARE, keeps_task_when_refined, RECHECK_LOOK_PAST, RECHECK_REFINED, \
    select_functional_grasp, select_task_grasp, SelectionConfig, SelectionError

JUDGE_CONTACT_M = 0.01        # aligned distance (true normals) under which a ground-truth point is touched
JUDGE = SelectionConfig(JUDGE_CONTACT_M, facing_cos=FACING_COS)   # ... where the hand's skin faces it
JUDGE_HAND_POINTS = 2048      # the judge's sampling of the hand surface (denser than the selector's 512)
DENSE_POINTS = 6000           # ground-truth surface samples per object
CLOUD_POINTS = 2048           # what the pipeline sees (a full cloud; a single view keeps what is visible)
MIN_PART_FRACTION = 0.02      # an object affords a task when its hold (and free) parts are at least this
# Held-out procedural families that afford at least one task beyond pick-up, and the evaluation split's
# seeds (the affordance network trains on split 0, its training-time validation uses seed 1000).
PROCEDURAL_FAMILIES = ('mug', 'cup', 'teapot', 'kettle', 'pitcher', 'wine_glass', 'bottle', 'jar', 'knife',
                       'scissors', 'pan', 'saucepan', 'spray_bottle', 'flashlight', 'ladle', 'hammer')
REAL_HELD_OUT = ('knife', 'water_bottle', 'flashlight', 'door_knob', 'toothpaste')
# The YCB scans the affordance network is evaluated on (DataConfig.ycb_eval) less the mustard bottle, which
# the sampler trained on (MultiDex's split): real household shapes that no model here ever saw.
YCB_HELD_OUT = ('ycb+025_mug', 'ycb+065-j_cups', 'ycb+031_spoon', 'ycb+044_flat_screwdriver')
VIEWS = ('full', 'single')
MODES = ('task', 'paper')                # the rules, both best-first (the planner's default validation)
ALL_MODES = ('task_all', 'paper_all')    # the rules among all of the first --validate-all candidates


@dataclass
class LabelledObject:
    """An object as the judge knows it: mesh and dense part-labelled surface points, in one frame."""

    name: str
    mesh: trimesh.Trimesh
    points: np.ndarray       # (D, 3) ground-truth surface samples
    labels: np.ndarray       # (D,) indices into SEEN_LABELS
    normals: np.ndarray = None   # (D, 3) the mesh's face normals at the samples

    def rotated(self, rotation: np.ndarray) -> 'LabelledObject':
        """Return the same object turned by ``rotation`` (3 x 3) about the origin."""
        mesh = self.mesh.copy()
        transform = np.eye(4)
        transform[:3, :3] = rotation
        mesh.apply_transform(transform)
        return LabelledObject(self.name, mesh, (self.points @ rotation.T).astype(np.float32), self.labels,
                              (self.normals @ rotation.T).astype(np.float32))


def procedural_object(family: str, index: int, seed: int = 0) -> LabelledObject:
    """Held-out procedural object ``index`` of ``family`` (the evaluation split's generator)."""
    rng = np.random.default_rng([seed, 1, 5000 + index, PROCEDURAL_FAMILIES.index(family)])
    mesh, face_labels = labelled_union(make_object(family, rng), SEEN_LABELS)
    points, faces = trimesh.sample.sample_surface(mesh, DENSE_POINTS, seed=rng)
    centre = points.mean(axis=0)
    mesh.apply_translation(-centre)
    return LabelledObject(f'procedural:{family}:{index}', mesh, (points - centre).astype(np.float32),
                          face_labels[faces], mesh.face_normals[faces].astype(np.float32))


def real_object(name: str, seed: int = 0) -> LabelledObject:
    """Return a rule-labelled real mesh (ContactDB ``knife``, YCB ``ycb+025_mug``), centred on its samples."""
    points, labels = sample_real(name, DENSE_POINTS, np.random.default_rng([seed, 11]))
    mesh = load_real(name)
    centre = points.mean(axis=0)
    mesh.apply_translation(-centre)
    points = (points - centre).astype(np.float32)
    return LabelledObject(qualified_name(name), mesh, points, labels, face_normals_at(mesh, points))


def benchmark_objects(procedural_per_family: int = 1, real: bool = True, seed: int = 0) -> list:
    """Every object of the benchmark, procedural first."""
    objects = [procedural_object(family, i, seed) for family in PROCEDURAL_FAMILIES
               for i in range(procedural_per_family)]
    return objects + ([real_object(name, seed) for name in REAL_HELD_OUT + YCB_HELD_OUT] if real else [])


def afforded_tasks(obj: LabelledObject, tasks: dict) -> list:
    """Tasks whose hold parts (and free parts, when the task has any) the object has."""
    fractions = np.bincount(obj.labels, minlength=len(SEEN_LABELS)) / len(obj.labels)

    def share(labels) -> float:
        return float(sum(fractions[SEEN_LABELS.index(label)] for label in labels))

    return [task for task in tasks.values() if share(task.hold) >= MIN_PART_FRACTION
            and (not task.free or share(task.free) >= MIN_PART_FRACTION)]


def task_text(task: Task) -> str:
    """Return the words a user would type for a task (its name, spelled out)."""
    return task.name.replace('_', ' ')


def pipeline_cloud(obj: LabelledObject, view: str, rng: np.random.Generator) -> tuple:
    """(points, camera position or None) of what the pipeline sees: a full cloud or one camera view.

    A robot knows where its camera is (the cloud's frame), so a single view comes with its viewpoint.
    """
    surface, _ = trimesh.sample.sample_surface(obj.mesh, CLOUD_POINTS * 2, seed=rng)
    surface = surface.astype(np.float32)
    if view == 'full':
        return surface[rng.choice(len(surface), CLOUD_POINTS, replace=False)], None
    seen, _, camera = partial_view_from(surface, np.zeros(len(surface), dtype=np.int64), rng)
    return seen, camera


@dataclass
class Judgement:
    """What the judge says of one chosen grasp."""

    valid: bool
    contacts: int
    hold_contacts: int
    free_contacts: int

    @property
    def success(self) -> bool:
        """Valid, touching, mostly on hold parts, nowhere on free parts."""
        return self.valid and self.contacts > 0 and 2 * self.hold_contacts >= self.contacts \
            and self.free_contacts == 0


@dataclass
class PosedHands:
    """K posed hand surface clouds: points and outward normals (K, M, 3)."""

    points: np.ndarray
    normals: np.ndarray

    def __getitem__(self, index) -> 'PosedHands':
        """Return the hands at ``index`` (an index array or a slice)."""
        return PosedHands(self.points[index], self.normals[index])

    @staticmethod
    def stack(hands: list) -> 'PosedHands':
        """Join single hands (each with M points) into one set."""
        return PosedHands(np.stack([h.points for h in hands]), np.stack([h.normals for h in hands]))


def posed_hands(model: HandModel, grasps: GraspSet) -> PosedHands:
    """Return the surface clouds (K, M, 3) with normals of ``grasps`` posed on ``model``."""
    with torch.no_grad():
        cloud = model.surface_cloud(model.config_from_grasp_set(grasps))
    return PosedHands(cloud.points.numpy(), cloud.normals.numpy())


def judge(obj: LabelledObject, task: Task, hands: PosedHands, valid: np.ndarray, facing: bool = True) -> list:
    """Judge K posed hands against the ground-truth parts; one Judgement per hand.

    ``facing`` False: the older judge, contact by aligned distance alone (reported beside the current one).
    """
    hold = np.isin(obj.labels, [SEEN_LABELS.index(label) for label in task.hold])
    free = np.isin(obj.labels, [SEEN_LABELS.index(label) for label in task.free])
    touching = contact_regions(obj.points, obj.normals, hands.points, JUDGE,
                               hands.normals if facing else None)
    return [Judgement(bool(ok), int(t.sum()), int((t & hold).sum()), int((t & free).sum()))
            for t, ok in zip(touching, valid)]


@dataclass
class CaseResult:
    """One (object, hand, view, task): what each rule chose and how the judge saw it."""

    object: str
    hand: str
    view: str
    task: str
    valid_candidates: int                          # of the --validate-all candidates
    achievable: bool                               # None without --validate-all
    chosen: dict = field(default_factory=dict)     # task / paper [/ task_all / paper_all] -> index (-1: none)
    success: dict = field(default_factory=dict)    # mode -> functional success
    detail: dict = field(default_factory=dict)     # mode -> judgement fields
    success_old_judge: dict = field(default_factory=dict)   # mode -> success by aligned distance alone
    understood: str = ''
    validated: dict = field(default_factory=dict)  # rule -> candidates best-first validated for its choice
    feasible: dict = field(default_factory=dict)   # task rule -> its choice holds and keeps free on the cloud
    seconds: float = 0.0
    hands: dict = field(default_factory=dict, repr=False)   # mode -> chosen posed hand (M, 3), for renders

    def row(self) -> dict:
        """Return the JSON-able record (without the hand clouds)."""
        record = asdict(self)
        record.pop('hands')
        return record


@dataclass(frozen=True)
class Ablation:
    """What the pipeline is given instead of what it computes, to tell where the failures come from.

    ``normals``: ``estimated`` (the pipeline's: free-space orientation, or towards the camera of a single
    view), ``centroid`` (the old rule: away from the centroid) or ``true`` (the mesh's, an oracle);
    ``segmentation``: ``model`` or ``oracle`` (the hold and free parts from the ground-truth labels);
    ``free_check``: the selector's ``aligned`` or ``distance`` test of the free parts;
    ``min_hold_fraction``: the task rule's share of contact on the hold parts (0, its default: one point);
    ``free_margin_m``: how close a hand point may come to a free part before it blocks it;
    ``unseen``: on a single view, the task rule also keeps the ``mirror``ed guess of the unseen side's free
    parts free (the selector's default), or ``none`` (what it sees only);
    ``free_threshold``: the task rule's maybe-free grade (SelectionConfig; 1 or ``task_threshold``: off);
    ``facing_cos``: the selector's facing test of contact (SelectionConfig; 1: off, contact by aligned
    distance alone; the judge keeps its own).
    """

    normals: str = 'estimated'
    segmentation: str = 'model'
    free_check: str = 'aligned'
    min_hold_fraction: float = SelectionConfig.min_hold_fraction
    preferred_hold_fraction: float = SelectionConfig.preferred_hold_fraction
    free_margin_m: float = SelectionConfig.free_margin_m
    unseen: str = 'mirror'
    free_threshold: float = SelectionConfig.free_threshold
    facing_cos: float = SelectionConfig.facing_cos

    def __post_init__(self):
        """Refuse unknown choices before any model loads."""
        for name, choices in ABLATION_CHOICES.items():
            if getattr(self, name) not in choices:
                raise ValueError(f'{name} {getattr(self, name)!r}; expected one of {choices}')
        self.selection_config()

    def selection_config(self) -> SelectionConfig:
        """Return the task rule's thresholds under this ablation (SelectionConfig validates them)."""
        return SelectionConfig(free_check=self.free_check, min_hold_fraction=self.min_hold_fraction,
                               preferred_hold_fraction=self.preferred_hold_fraction,
                               free_margin_m=self.free_margin_m, free_threshold=self.free_threshold,
                               facing_cos=self.facing_cos)

    def normals_of(self, cloud: np.ndarray, camera, true_normals: np.ndarray) -> np.ndarray:
        """Return the normals the selector works with."""
        if self.normals == 'true':
            return true_normals
        if self.normals == 'centroid':
            return estimate_normals(cloud, orientation='centroid')
        return estimate_normals(cloud, viewpoint=camera)

    def segmentation_of(self, segmentation: TaskSegmentation, task: Task, true_labels: np.ndarray):
        """Return the segmentation the selector works with (the model's, or the true hold and free parts)."""
        if self.segmentation == 'model':
            return segmentation
        hold = np.isin(true_labels, [SEEN_LABELS.index(label) for label in task.hold]).astype(np.float32)
        free = np.isin(true_labels, [SEEN_LABELS.index(label) for label in task.free]).astype(np.float32)
        return replace(segmentation, hold=hold, free=free)


ABLATION_CHOICES = {'normals': ('estimated', 'centroid', 'true'), 'segmentation': ('model', 'oracle'),
                    'free_check': FREE_CHECKS, 'unseen': ('mirror', 'none')}


class _Verdicts:
    """Physics verdicts of one candidate set, computed on demand (best-first asks for a few) and kept."""

    def __init__(self, bench: 'FunctionalBenchmark', obj: LabelledObject, cloud: np.ndarray, sampled):
        self.bench, self.obj, self.sampled = bench, obj, sampled
        n = len(sampled)
        self.checked = np.zeros(n, dtype=bool)
        self.valid = np.zeros(n, dtype=bool)          # the pipeline's verdict (mesh or cloud model)
        self.true_valid = np.zeros(n, dtype=bool)     # on the true mesh
        self.hands = [None] * n        # refined PosedHands of one grasp (the selector's sampling)
        self.judged = [None] * n       # the same, the judge's denser sampling
        self.mesh_target = bench.validator.prepare_object(mesh=obj.mesh)
        self.target = self.mesh_target if bench.physics == 'mesh' else \
            bench.validator.prepare_object(cloud=cloud)

    def ensure(self, index) -> None:
        """Validate the candidates of ``index`` not validated yet."""
        todo = np.array([i for i in np.atleast_1d(index) if not self.checked[i]], dtype=np.int64)
        if len(todo) == 0:
            return
        grasps = self.sampled.subset(todo)
        validated, _ = self.bench.validator.validate(grasps, self.target)
        self.valid[todo] = np.asarray(validated.extras['valid'], dtype=bool)
        if self.target is self.mesh_target:
            self.true_valid[todo] = self.valid[todo]
        else:                                         # the verdict that counts is on the true mesh
            truth, _ = self.bench.validator.validate(grasps, self.mesh_target)
            self.true_valid[todo] = np.asarray(truth.extras['valid'], dtype=bool)
        hands = self.bench.posed(grasps.hand, validated, 512)
        judged = self.bench.posed(grasps.hand, validated, JUDGE_HAND_POINTS)
        for k, i in enumerate(todo):
            self.hands[i], self.judged[i] = hands[k], judged[k]
        self.checked[todo] = True

    def hands_of(self, index) -> PosedHands:
        """Selector hand clouds (K, M, 3) of validated candidates."""
        return PosedHands.stack([self.hands[i] for i in index])

    def judged_of(self, index) -> PosedHands:
        """Judge hand clouds (K, M', 3) of validated candidates."""
        return PosedHands.stack([self.judged[i] for i in index])


class FunctionalBenchmark:
    """The models and the physics, loaded once; ``run_case`` does one (object, hand, view).

    Both rules run best-first: the rule ranks all ``best_first_candidates`` on the cloud before any physics,
    they are validated in that order ``batch`` at a time and the first valid one is taken. With
    ``candidates`` > 0 the first ``candidates`` are also all validated and each rule selects among the valid
    ones (``task_all``, ``paper_all``), and achievable is measured.
    """

    def __init__(self, physics: str = 'mesh', candidates: int = 0, seed: int = 0, workers: int = 2,
                 affordance_checkpoint=None, best_first_candidates: int = 256, batch: int = 8,
                 max_validated: int = 64, ablation: Ablation = Ablation(), guidance=None,
                 hold_sampling: float = HOLD_SAMPLING_SHARE,
                 hold_part_max_share: float = HOLD_PART_MAX_SHARE, hold_sampler=None,
                 hold_weight: float = 1.0, affordance_rotations: int = DEFAULT_ROTATIONS,
                 recheck_refined: bool = RECHECK_REFINED, recheck_look_past: int = RECHECK_LOOK_PAST,
                 sampler_checkpoint=None):
        """Load the sampler, the affordance network and the physics validator.

        ``sampler_checkpoint``: the sampler's weights (default: the shipped ones).

        ``affordance_rotations``: the segmentation averaged over that many rotations of the cloud
        (``AffordanceSegmenter``'s ``rotations``, the node's default; 1: the bare network).

        ``guidance``: the sampler's collision guidance (``dexgrasp_sampler.guidance.GuidanceConfig``;
        default none, as ``sampler_node``). ``hold_sampling``: this share of the best-first candidates is
        sampled on the task's hold part alone when it is a small part (``selection.hold_part_cloud``), in
        place of as many whole-cloud ones (the planner's default; 0: all on the whole cloud);
        ``hold_part_max_share``: the largest share of the cloud a hold part may be to be sampled on.
        ``hold_sampler``: a hold-mask checkpoint; the part's grasps are then sampled on the whole cloud
        with the part as the hold region, guidance weight ``hold_weight`` (``GraspSampler.sample``).
        ``recheck_refined`` (the planner's default): the task rule's best-first takes the first valid
        candidate whose refined hand still keeps the task (``selection.keeps_task_when_refined``), looking
        in the batch of the first valid one and at most ``recheck_look_past`` candidates past it; when none
        does, the first valid one, as without it.
        """
        if not 0.0 <= hold_sampling < 1.0:
            raise ValueError(f'hold_sampling {hold_sampling}; expected a share in [0, 1)')
        self.hold_sampling, self.hold_part_max_share = hold_sampling, hold_part_max_share
        from dexgrasp_physics.params import PhysicsParams
        from dexgrasp_physics.validator import PhysicsValidator
        from dexgrasp_sampler.guidance import UNGUIDED
        from dexgrasp_sampler.sampler import GraspSampler
        self.physics, self.candidates, self.seed = physics, candidates, seed
        self.guidance = guidance or UNGUIDED
        self.best_first_candidates, self.batch = best_first_candidates, batch
        self.max_validated = max_validated
        self.sampler = GraspSampler(sampler_checkpoint, device='cpu')
        self.hold_sampler = GraspSampler(hold_sampler, device='cpu') if hold_sampler else None
        self.hold_weight = hold_weight
        self.recheck_refined, self.recheck_look_past = recheck_refined, recheck_look_past
        self.segmenter = AffordanceSegmenter(affordance_checkpoint, rotations=affordance_rotations)
        self.validator = PhysicsValidator(PhysicsParams(), workers=workers)
        self.tasks = load_task_table()
        self.ablation = ablation
        self.config = ablation.selection_config()
        self._hands = {}

    def close(self):
        """Stop the physics workers."""
        self.validator.close()

    def posed(self, hand: str, grasps, points: int) -> PosedHands:
        """Hand surface clouds (K, points, 3) with normals of a GraspSet (cached hand models)."""
        key = (hand, points)
        if key not in self._hands:
            self._hands[key] = HandModel(hand, n_surface_points=points)
        return posed_hands(self._hands[key], grasps)

    def run_case(self, obj: LabelledObject, hand: str, view: str, case_seed: int) -> list:
        """Every afforded task of one (object, hand, view) on one set of candidates."""
        started = time.perf_counter()
        rng = np.random.default_rng(case_seed)
        cloud, camera = pipeline_cloud(obj, view, rng)
        total = max(self.candidates, self.best_first_candidates)
        sampled = self.sampler.sample(cloud, hand, total, seed=case_seed, guidance=self.guidance).grasps
        verdicts = _Verdicts(self, obj, cloud, sampled)
        first = np.arange(self.candidates)
        verdicts.ensure(first)
        unvalidated_hands = self.posed(hand, sampled, 512)
        truth = cKDTree(obj.points).query(cloud)[1]     # the ground-truth point nearest each cloud point
        normals = self.ablation.normals_of(cloud, camera, obj.normals[truth])
        viewpoint = camera if self.ablation.unseen == 'mirror' else None   # the selector's single-view guess
        results, part_sets = [], {}
        for task in afforded_tasks(obj, self.tasks):
            segmented = self.segmenter.segment_task(cloud, task_text(task), viewpoint=camera)
            segmentation = self.ablation.segmentation_of(segmented, task, obj.labels[truth])
            case = CaseResult(obj.name, hand, view, task.name, int(verdicts.valid[first].sum()), None,
                              understood=segmentation.task.task.name)
            task_verdicts, task_hands = self._candidates_for(segmentation, cloud, hand, case_seed, obj,
                                                             (verdicts, unvalidated_hands), part_sets)
            chosen_from = {}
            for rule in MODES:
                case.chosen[rule], case.validated[rule], feasible = self._best_first(
                    rule, cloud, normals, segmentation, task_hands, task_verdicts, viewpoint)
                chosen_from[rule] = task_verdicts
                if feasible is not None:
                    case.feasible[rule] = feasible
            if len(first):
                everyone = judge(obj, task, verdicts.judged_of(first), verdicts.true_valid[first])
                case.achievable = any(j.success for j in everyone)
                hands, valid = verdicts.hands_of(first), verdicts.valid[first]
                for rule, mode in zip(MODES, ALL_MODES):
                    case.chosen[mode] = self._choose(rule, cloud, normals, segmentation, hands, valid,
                                                     viewpoint)
                    chosen_from[mode] = verdicts
            for mode, index in case.chosen.items():
                source = chosen_from[mode]
                judgement = judge(obj, task, source.judged_of([index]), source.true_valid[[index]])[0] \
                    if index >= 0 else Judgement(False, 0, 0, 0)
                case.success[mode] = judgement.success
                case.detail[mode] = asdict(judgement)
                case.success_old_judge[mode] = index >= 0 and judge(
                    obj, task, source.judged_of([index]), source.true_valid[[index]], facing=False)[0].success
            case.hands = {mode: chosen_from[mode].hands[i].points for mode, i in case.chosen.items()
                          if i >= 0}
            results.append(case)
        elapsed = time.perf_counter() - started
        for case in results:
            case.seconds = elapsed / max(len(results), 1)
        return results

    def _candidates_for(self, segmentation, cloud, hand, case_seed, obj, whole, part_sets) -> tuple:
        """(verdicts, posed hands) of the best-first candidates of one task.

        ``whole`` is the case's whole-cloud candidates; under ``hold_sampling``, a task whose hold part is
        small gets its last share replaced by grasps sampled on that part (kept in ``part_sets`` by hold
        region, so tasks that hold the same part share them and their verdicts).
        """
        verdicts, _ = whole
        extra = int(round(self.hold_sampling * len(verdicts.sampled)))
        part = hold_part_mask(segmentation.hold, segmentation.free, TASK_REGION_THRESHOLD,
                              self.hold_part_max_share) if extra else None
        if part is None:
            return whole
        key = part.tobytes()
        if key not in part_sets:
            kept = verdicts.sampled.subset(np.arange(len(verdicts.sampled) - extra))
            if self.hold_sampler is not None:
                on_part = self.hold_sampler.sample(cloud, hand, extra, seed=case_seed + 1,
                                                   guidance=self.guidance, hold=part,
                                                   hold_weight=self.hold_weight).grasps
            else:
                on_part = self.sampler.sample(cloud[part], hand, extra, seed=case_seed + 1,
                                              guidance=self.guidance).grasps
            candidates = GraspSet.concatenate([kept, on_part])
            part_sets[key] = (_Verdicts(self, obj, cloud, candidates), self.posed(hand, candidates, 512))
        return part_sets[key]

    def _choose(self, mode, cloud, normals, segmentation, hands, valid, viewpoint) -> int:
        """Return the index (into all candidates) the rule picks among the valid ones, -1 when it cannot."""
        index = np.flatnonzero(valid)
        if len(index) == 0:
            return -1
        try:
            selection = self._rank(mode, cloud, normals, segmentation, hands[index], viewpoint)
        except SelectionError:
            return -1
        return int(index[selection.best])

    def _rank(self, mode, cloud, normals, segmentation, hands, viewpoint=None):
        if mode == 'paper':
            return select_functional_grasp(cloud, normals, segmentation.scores, segmentation.threshold,
                                           hands.points, replace(self.config, mode='paper'), hands.normals)
        return select_task_grasp(cloud, normals, segmentation.hold, segmentation.free, TASK_REGION_THRESHOLD,
                                 hands.points, self.config, viewpoint, hands.normals)

    def _best_first(self, rule, cloud, normals, segmentation, hands, verdicts, viewpoint) -> tuple:
        """(chosen index or -1, candidates validated, feasible): rank before physics, validate in order.

        With ``recheck_refined`` (task rule) the first valid candidate that still keeps the task on its
        refined pose is taken, else the first valid one; ``feasible`` is then that check's verdict.

        ``feasible`` (task rule; None for the paper's) says whether the selector, reading the cloud and the
        parts it was given, believed its choice holds the hold parts and keeps the free parts free: a
        failure it believed feasible is the parts' or the cloud's fault, one it did not is the candidates'.
        """
        try:
            selection = self._rank(rule, cloud, normals, segmentation, hands, viewpoint)
        except SelectionError:
            return -1, 0, None
        order = selection.order[:self.max_validated]
        recheck = self.recheck_refined and rule == 'task'
        first_valid, stop_at = -1, len(order)
        for start in range(0, len(order), self.batch):
            if start >= stop_at:
                return first_valid, start, False
            chunk = order[start:start + self.batch]
            verdicts.ensure(chunk)
            for i in chunk:
                if not verdicts.valid[i]:
                    continue
                if not recheck:
                    feasible = None if selection.holds is None else \
                        bool(selection.holds[i] and selection.free_touched[i] == 0)
                    return int(i), start + len(chunk), feasible
                if first_valid < 0:
                    first_valid, stop_at = int(i), start + len(chunk) + self.recheck_look_past
                if self._keeps_task_refined(cloud, normals, segmentation, verdicts.hands_of([i]), viewpoint):
                    return int(i), start + len(chunk), True
        return first_valid, len(order), (False if first_valid >= 0 else None)

    def _keeps_task_refined(self, cloud, normals, segmentation, refined: PosedHands, viewpoint) -> bool:
        """Return whether one validated candidate's refined hand still keeps the task (as the planner)."""
        return bool(keeps_task_when_refined(cloud, normals, segmentation.hold, segmentation.free,
                                            TASK_REGION_THRESHOLD, refined.points, refined.normals,
                                            self.config, viewpoint)[0])


def case_key(obj_name: str, hand: str, view: str) -> str:
    """Key of one (object, hand, view) in the results file."""
    return f'{obj_name}|{hand}|{view}'


def load_results(path: Path) -> list:
    """Read the JSON-lines results written so far (the benchmark resumes from them)."""
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def modes_in(rows: list) -> tuple:
    """Return the modes the rows carry, in report order."""
    present = {mode for r in rows for mode in r['success']}
    return tuple(mode for mode in MODES + ALL_MODES if mode in present)


def summarize(rows: list, hands=HAND_NAMES) -> dict:
    """Functional success per mode, achievable, validations, per (view, hand), with five-hand means."""
    table, modes = {}, modes_in(rows)
    for view in VIEWS:
        for hand in hands:
            subset = [r for r in rows if r['view'] == view and r['hand'] == hand]
            if not subset:
                continue
            entry = {mode: 100.0 * np.mean([r['success'][mode] for r in subset]) for mode in modes}
            achievable = [r['achievable'] for r in subset if r['achievable'] is not None]
            old_judge = [r['success_old_judge']['task'] for r in subset
                         if 'task' in r.get('success_old_judge', {})]
            entry.update(task_old_judge=100.0 * np.mean(old_judge) if len(old_judge) == len(subset)
                         else float('nan'),
                         achievable=100.0 * np.mean(achievable) if achievable else float('nan'),
                         cases=len(subset),
                         validated=float(np.mean([r['validated']['task'] for r in subset])))
            table[(view, hand)] = entry
        per_hand = [table[(view, h)] for h in hands if (view, h) in table]
        if per_hand:
            table[(view, 'mean')] = {key: float(np.mean([p[key] for p in per_hand])) for key in per_hand[0]}
    return table


def task_dependence(rows: list, tasks: dict) -> dict:
    """Per view and rule: how often two tasks with different hold/free parts choose different grasps.

    Pairs are of tasks on the same candidates (same object, hand and view).
    """
    out = {}
    for view in VIEWS:
        groups = {}
        for r in rows:
            if r['view'] == view:
                groups.setdefault((r['object'], r['hand']), []).append(r)
        for mode in modes_in(rows):
            differ = pairs = 0
            for cases in groups.values():
                for i, a in enumerate(cases):
                    for b in cases[i + 1:]:
                        ta, tb = tasks[a['task']], tasks[b['task']]
                        if (set(ta.hold), set(ta.free)) == (set(tb.hold), set(tb.free)):
                            continue
                        if a['chosen'][mode] < 0 or b['chosen'][mode] < 0:
                            continue
                        pairs += 1
                        differ += a['chosen'][mode] != b['chosen'][mode]
            out[(view, mode)] = (100.0 * differ / pairs if pairs else float('nan'), pairs)
    return out


def per_task(rows: list) -> dict:
    """Functional success per (task, view) for both rules, pooled over hands and objects."""
    out = {}
    for r in rows:
        entry = out.setdefault((r['task'], r['view']), {mode: [] for mode in r['success']})
        for mode in r['success']:
            entry.setdefault(mode, []).append(r['success'][mode])
    return {key: {k: 100.0 * np.mean(v) for k, v in value.items()} | {'cases': len(value['task'])}
            for key, value in out.items()}


def same_judge(rows: list, before: list) -> bool:
    """Return whether ``before`` was judged as ``rows`` are (False: it predates the facing test)."""
    return all('success_old_judge' in r for r in before) or not all('success_old_judge' in r for r in rows)


def paired_comparison(rows: list, before: list, mode: str = 'task') -> dict:
    """Per view: cases both runs judged, how many succeed only in ``rows`` / only in ``before``, sign test.

    Cases are matched by (object, hand, view, task); with the benchmark's seeds both runs saw the same
    rotations, clouds and candidates, so a difference is the change under test (p: two-sided sign test
    on the discordant cases). Against a run from before the facing test, this run's older-judge verdicts
    are compared (one judge on both sides).

    The tasks of one (object, hand, view) share its candidate set, so their verdicts move together when
    the candidates change (another sampler): ``clusters_better`` / ``clusters_worse`` count the (object,
    hand) pairs whose success rate over their tasks rose / fell, and ``cluster_p`` is the sign test on
    those, the honest test for such a change. For a change of the selector alone, ``p`` is the sharper one.
    """
    from scipy.stats import binomtest
    ours = 'success' if same_judge(rows, before) else 'success_old_judge'

    def keyed(table, key='success'):
        return {(r['object'], r['hand'], r['view'], r['task']): r[key][mode] for r in table
                if mode in r.get(key, {})}
    now, then = keyed(rows, ours), keyed(before)
    out = {}
    for view in VIEWS:
        common = [key for key in now if key[2] == view and key in then]
        if not common:
            continue
        gained = sum(now[k] and not then[k] for k in common)
        lost = sum(then[k] and not now[k] for k in common)
        out[view] = {'cases': len(common), 'now': 100.0 * np.mean([now[k] for k in common]),
                     'before': 100.0 * np.mean([then[k] for k in common]), 'gained': gained, 'lost': lost,
                     'p': binomtest(gained, gained + lost).pvalue if gained + lost else 1.0,
                     **_cluster_sign_test(common, now, then)}
    return out


def _cluster_sign_test(common: list, now: dict, then: dict) -> dict:
    """Sign test over (object, hand) clusters of cases: how many rose, how many fell (paired_comparison)."""
    from scipy.stats import binomtest
    change = {}
    for key in common:
        change[key[:2]] = change.get(key[:2], 0) + int(now[key]) - int(then[key])
    better = sum(delta > 0 for delta in change.values())
    worse = sum(delta < 0 for delta in change.values())
    return {'clusters': len(change), 'clusters_better': better, 'clusters_worse': worse,
            'cluster_p': binomtest(better, better + worse).pvalue if better + worse else 1.0}


def random_rotation(seed: int) -> np.ndarray:
    """Return the object's pose of one case (any orientation: the pipeline must not care)."""
    return Rotation.random(random_state=seed).as_matrix()
