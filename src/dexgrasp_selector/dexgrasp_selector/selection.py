"""The Functional Discriminator's second half: contact regions against the task's regions.

* Contact region of a grasp: the object points within ``contact_threshold_m`` of the posed hand by
  GenDexGrasp's *aligned distance*, ``D(o, H) = min_h exp(gamma * (1 - <unit(h - o), n_o>)) * |h - o|``:
  a hand point straight out along the object normal counts at its distance, one beside or behind the
  surface counts up to e^(2 gamma) times farther, so points that merely pass by do not count as contact.
  Since the factor is at least 1, only hand points within the threshold in plain distance can count: a
  KD-tree finds those pairs, and the aligned distance is evaluated on them alone (same masks as the dense
  K x N x M evaluation, a small fraction of the work). With the posed hand's outward normals, a pair
  counts only where the hand's skin faces the surface (normals opposed by more than 60 degrees,
  ``facing_cos``): the refinement presses fingers about 3 mm into the object, so a finger on the outer wall
  of a mug with a 4 mm wall ended up 1 mm from the inner wall, in aligned distance inside the threshold
  (a factor e^2 over 1 mm), and "touched" the inside it cannot reach; its normal points the same way as the
  inner wall's, so the facing test drops it, while a finger over the rim or in the opening faces the
  surface and still counts. The functional benchmark's judge counts contact so (``FACING_COS``); the
  selector's default is off (``facing_cos`` 1): it ranks the sampled, unrefined hands, which sink into the
  cloud; there the test on contact alone changed nothing and on the free parts too it lost cases (README).
* ``task`` mode (default): the task names parts to hold and parts to keep free. A grasp *keeps the free
  parts free* when no free-region point has a hand point within ``free_margin_m`` by aligned distance
  (``free_check: aligned``, default): a finger over the spout or in the opening blocks it, a finger on
  the outer wall of a mug does not block the inner wall 4 mm behind it (in plain distance,
  ``free_check: distance``, it did, and every body grasp of a mug failed "pour"); among those with
  contact on the hold region, the smallest Chamfer distance from contact region to hold region wins. When
  no candidate keeps the free parts free, the best compromise (fewest free points touched) wins and the
  selection says so. Free parts come in two grades (``select_task_grasp``): *surely free* (a free label is
  the point's arg-max) must be kept free; *maybe free* (a free label is a close second, ``free_threshold``)
  is kept free when some candidate can: the network under-covers free parts (a rim or spout is often its
  second choice), most of all on single views, and demanding both grades outright leaves nothing to hold
  where a free label is a close second everywhere (the shipped example mug). On a single view
  (``viewpoint``) the free parts of the unseen side are guessed by mirroring the seen side
  (``dexgrasp_hands.objects.mirrored_unseen_side``) and kept free too. ``min_hold_fraction`` (default 0:
  one contact point is enough) can demand that a share of the contact lie on the hold region, as the
  functional judge does (half); measured on 340 cases it changed 22 choices for 7 successes gained and 5
  lost (the Chamfer term already prefers grasps on the hold region), so it is off. The softer
  ``preferred_hold_fraction`` (default 0: off) only ranks the feasible grasps with that share first; at
  0.5 it gained 7 and lost 3 cases on full clouds and gained 1 and lost 5 on single views (tuning split,
  the selector README), no significant change either way, so it is off too.
* ``paper`` mode: the paper's rule (Sec. 3.4), the valid grasp whose contact region has the smallest
  Chamfer distance (squared terms, Fan et al. 2017) to the text's affordance region. It puts the hand *on*
  the named region: for "pour" that is the spout.
"""
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from dexgrasp_hands.objects import mirrored_unseen_side

SELECTION_MODES = ('task', 'paper')
FREE_CHECKS = ('aligned', 'distance', 'facing')
# When no point has a hold label as its arg-max (a small handle the network calls wrap_grasp), the hold region
# falls back to the points whose best hold label is at least half as likely as their winner; the selection
# says so (``Selection.hold_relaxed``) instead of refusing.
RELAXED_HOLD_THRESHOLD = 0.5
# A single view's unseen side is guessed by mirroring the seen side (dexgrasp_hands.objects); a mirrored
# copy within this of a seen point lies on a side the camera saw, and is dropped.
UNSEEN_GAP_M = 0.01
# A hold region is a part worth sampling grasps on alone (hold_part_cloud) with at least this many points and
# at most this share of the cloud: a handle, a stem, a knife's grip; not a mug's body.
HOLD_PART_MIN_POINTS = 32
HOLD_PART_MAX_SHARE = 0.4
# The share of a plan's candidates sampled on such a part (selector_node's hold_sampling, the benchmark's
# --hold-sampling): measured on the functional benchmark, selector README.
HOLD_SAMPLING_SHARE = 0.5
# Contact where the hand's skin faces the surface: outward normals opposed by more than 60 degrees. The
# functional judge counts contact so; the selector may (``facing_cos``), off by default: it reads unrefined
# hands that sink into the cloud, and on the functional benchmark the test did not help there (README).
FACING_COS = -0.5
# After physics the hand sits on the surface (refined), so its contact can be read as the judge reads it:
# facing contact, most of it on the hold parts.
REFINED_HOLD_FRACTION = 0.5
# The planner's defaults for that check (selector_node's recheck_refined, recheck_look_past; the functional
# benchmark's --no-recheck-refined, --recheck-look-past): on, and no physics beyond the batch of the first
# valid grasp. Measured: selector README, *Checking the refined grasp*.
RECHECK_REFINED = True
RECHECK_LOOK_PAST = 0


class SelectionError(ValueError):
    """No grasp can be selected; the message says why (no valid grasp, empty affordance region, ...)."""


@dataclass(frozen=True)
class SelectionConfig:
    """Thresholds of the Functional Discriminator."""

    contact_threshold_m: float = 0.01
    aligned_gamma: float = 1.0
    min_contact_points: int = 1
    mode: str = 'task'
    free_margin_m: float = 0.015      # a hand point this close to a free part blocks it
    free_check: str = 'aligned'       # 'aligned': margin in aligned distance (in front of the part), or plain
    min_hold_fraction: float = 0.0    # task mode: share of a grasp's contact that must be on hold parts
    preferred_hold_fraction: float = 0.0  # task mode: among feasible grasps, those with this share go first
    free_threshold: float = 0.3       # task mode: maybe free from this free score (surely: task_threshold)
    facing_cos: float = 1.0           # with hand normals, a pair counts if n_hand . n_object <= this (1: off)

    def __post_init__(self):
        """Refuse an unknown mode or free check, a share outside [0, 1] or a negative margin at once."""
        if self.free_margin_m < 0.0:
            raise ValueError(f'free_margin_m {self.free_margin_m}; expected >= 0')
        if not -1.0 <= self.facing_cos <= 1.0:
            raise ValueError(f'facing_cos {self.facing_cos}; expected a cosine in [-1, 1]')
        if not 0.0 < self.free_threshold <= 1.0:
            raise ValueError(f'free_threshold {self.free_threshold}; expected a score in (0, 1]')
        for name in ('min_hold_fraction', 'preferred_hold_fraction'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f'{name} {getattr(self, name)}; expected a share in [0, 1]')
        if self.mode not in SELECTION_MODES:
            raise ValueError(f'selection mode {self.mode!r}; expected one of {SELECTION_MODES}')
        if self.free_check not in FREE_CHECKS:
            raise ValueError(f'free check {self.free_check!r}; expected one of {FREE_CHECKS}')


@dataclass
class Selection:
    """Ranking of the candidates: order (best first, only grasps with contact), per-grasp figures."""

    order: np.ndarray                 # indices into the candidates, best first
    chamfer_m2: np.ndarray            # (K,) Chamfer distance to the target region in m^2, inf without contact
    contact_points: np.ndarray        # (K,) object points in each grasp's contact region
    contact_masks: np.ndarray         # (K, N) bool, the contact regions
    affordance_mask: np.ndarray       # (N,) bool, the target region (hold region in task mode)
    hold_contacts: np.ndarray = None  # (K,) contact points on the hold region (task mode)
    free_touched: np.ndarray = None   # (K,) free-region points within the margin of the hand (task mode)
    free_mask: np.ndarray = None      # (N,) bool, the free region (task mode)
    mode: str = 'paper'
    hold_relaxed: bool = False        # task mode: the hold region is the relaxed one (no hold arg-max point)
    holds: np.ndarray = None          # (K,) bool, enough of the contact on the hold region (task mode)
    unseen_free: int = 0              # task mode, single view: guessed free points on the unseen side
    keeps_maybe_free: np.ndarray = None  # (K,) task mode: also feasible for the maybe-free parts

    @property
    def best(self) -> int:
        """Index of the chosen grasp."""
        return int(self.order[0])

    @property
    def keeps_free(self) -> bool:
        """True when the chosen grasp leaves every free part free (always true in paper mode)."""
        return self.free_touched is None or int(self.free_touched[self.best]) == 0

    @property
    def feasible(self) -> int:
        """How many candidates hold the hold region and keep the free parts free."""
        if self.free_touched is None:
            return len(self.order)
        return int(((self.free_touched == 0) & self.holds).sum())


def contact_regions(object_points: np.ndarray, object_normals: np.ndarray, hand_points: np.ndarray,
                    config: SelectionConfig, hand_normals: np.ndarray | None = None) -> np.ndarray:
    """Boolean contact masks (K, N) of object points for K posed hand clouds (K, M, 3).

    ``hand_normals`` (K, M, 3), the hand's outward normals: only pairs whose normals are opposed
    (``config.facing_cos``) count; without them, every pair within the aligned distance does.
    """
    points = np.asarray(object_points, dtype=np.float64)
    normals = np.asarray(object_normals, dtype=np.float64)
    masks = np.zeros((len(hand_points), len(points)), dtype=bool)
    if len(points) == 0:
        return masks
    tree = cKDTree(points)
    for k, hand in enumerate(np.asarray(hand_points, dtype=np.float64)):
        pairs = tree.sparse_distance_matrix(cKDTree(hand), config.contact_threshold_m, output_type='ndarray')
        if len(pairs) == 0:
            continue
        obj, hnd, distance = pairs['i'], pairs['j'], np.maximum(pairs['v'], 1e-9)
        cosine = ((hand[hnd] - points[obj]) * normals[obj]).sum(-1) / distance
        touching = np.exp(config.aligned_gamma * (1.0 - cosine)) * distance < config.contact_threshold_m
        if hand_normals is not None and config.facing_cos < 1.0:     # 1: off (a dot may round above 1)
            facing = (np.asarray(hand_normals[k], dtype=np.float64)[hnd] * normals[obj]).sum(-1)
            touching &= facing <= config.facing_cos
        masks[k, obj[touching]] = True
    return masks


def aligned_distance_dense(object_points: np.ndarray, object_normals: np.ndarray, hand_points: np.ndarray,
                           gamma: float = 1.0) -> np.ndarray:
    """Return the (K, N) aligned distance by the full K x N x M evaluation (the reference of the tests)."""
    offsets = hand_points[:, None, :, :] - object_points[None, :, None, :]
    distance = np.maximum(np.linalg.norm(offsets, axis=-1), 1e-9)
    cosine = (offsets * object_normals[None, :, None, :]).sum(-1) / distance
    return (np.exp(gamma * (1.0 - cosine)) * distance).min(axis=-1)


def chamfer_distance_m2(region_a: np.ndarray, region_b: np.ndarray, tree_b: cKDTree | None = None) -> float:
    """Symmetric Chamfer distance with squared Euclidean terms (the paper's d_CD), m^2."""
    tree_b = tree_b if tree_b is not None else cKDTree(region_b)
    a_to_b, _ = tree_b.query(region_a)
    b_to_a, _ = cKDTree(region_a).query(region_b)
    return float((a_to_b ** 2).mean() + (b_to_a ** 2).mean())


def free_points_touched(free_points: np.ndarray, hand_points: np.ndarray, margin_m: float,
                        free_normals: np.ndarray | None = None, gamma: float = 1.0,
                        hand_normals: np.ndarray | None = None, facing_cos: float = 1.0) -> np.ndarray:
    """(K,) how many free-region points have a posed hand (K, M, 3) within ``margin_m``.

    With ``free_normals`` the margin is in aligned distance (a hand point beside or behind the surface
    counts up to e^(2 gamma) times farther), and with ``hand_normals`` too only where the hand faces the
    part (``contact_regions``); else in plain distance.
    """
    if len(free_points) == 0:
        return np.zeros(len(hand_points), dtype=np.int64)
    if free_normals is not None:
        near = SelectionConfig(contact_threshold_m=margin_m, aligned_gamma=gamma, facing_cos=facing_cos)
        return contact_regions(free_points, free_normals, hand_points, near,
                               hand_normals).sum(axis=1).astype(np.int64)
    touched = []
    for hand in hand_points:
        distance, _ = cKDTree(hand).query(free_points, distance_upper_bound=margin_m)
        touched.append(int(np.isfinite(distance).sum()))
    return np.asarray(touched, dtype=np.int64)


def affordance_region(scores: np.ndarray, threshold: float, what: str = 'affordance') -> np.ndarray:
    """Boolean mask of points scoring at least ``threshold``; SelectionError when it is empty."""
    mask = np.asarray(scores) >= threshold
    if not mask.any():
        best = float(np.max(scores)) if len(scores) else float('nan')
        raise SelectionError(f'{what} region is empty: no point scores >= {threshold:.2f} '
                             f'(highest score {best:.2f}); lower the threshold or rephrase the text')
    return mask


def _contacts_and_chamfer(object_points, object_normals, hand_points, target_mask, config,
                          hand_normals=None) -> tuple:
    """Return (contact masks, counts, Chamfer to the target, grasps with contact); raise when none touches."""
    if len(hand_points) == 0:
        raise SelectionError('no physically valid grasp to choose from')
    masks = contact_regions(object_points, object_normals, hand_points, config, hand_normals)
    counts = masks.sum(axis=1)
    chamfer = _chamfer_to(object_points, masks, counts, target_mask, config)
    return masks, counts, chamfer, _touching(counts, config)


def _chamfer_to(points, masks, counts, target_mask, config) -> np.ndarray:
    """Return (K,) the Chamfer distance from each contact region to the target (inf: too little contact)."""
    target = points[target_mask]
    tree = cKDTree(target)
    chamfer = np.full(len(masks), np.inf)
    for k in np.flatnonzero(counts >= config.min_contact_points):
        chamfer[k] = chamfer_distance_m2(points[masks[k]], target, tree)
    return chamfer


def _touching(counts, config) -> np.ndarray:
    """Return the indices of the grasps with enough contact; SelectionError when none has."""
    touching = np.flatnonzero(counts >= config.min_contact_points)
    if len(touching) == 0:
        raise SelectionError(f'none of the {len(counts)} valid grasps touches the object: no object '
                             f'point within {config.contact_threshold_m * 1000:.0f} mm (aligned distance)')
    return touching


def select_functional_grasp(object_points: np.ndarray, object_normals: np.ndarray,
                            affordance_scores: np.ndarray, affordance_threshold: float,
                            hand_points: np.ndarray, config: SelectionConfig = SelectionConfig(),
                            hand_normals: np.ndarray | None = None) -> Selection:
    """Rank K valid grasps (posed hand clouds (K, M, 3)) by Chamfer distance to the region (paper rule).

    ``hand_normals`` (K, M, 3): contact only where the hand faces the surface (``contact_regions``).
    """
    if len(hand_points) == 0:
        raise SelectionError('no physically valid grasp to choose from')
    affordance_mask = affordance_region(affordance_scores, affordance_threshold)
    masks, counts, chamfer, with_contact = _contacts_and_chamfer(object_points, object_normals, hand_points,
                                                                 affordance_mask, config, hand_normals)
    order = with_contact[np.argsort(chamfer[with_contact], kind='stable')]
    return Selection(order, chamfer, counts, masks, affordance_mask)


def select_task_grasp(object_points: np.ndarray, object_normals: np.ndarray, hold_scores: np.ndarray,
                      free_scores: np.ndarray, region_threshold: float, hand_points: np.ndarray,
                      config: SelectionConfig = SelectionConfig(), viewpoint=None,
                      hand_normals: np.ndarray | None = None) -> Selection:
    """Task rule: hold the hold parts, keep the free parts free; Chamfer to the hold region breaks ties.

    Free parts come in two grades: *surely free*, ``free_scores >= region_threshold`` (a free label is the
    point's most likely one; the map's ``task_threshold``), and *maybe free*, ``free_scores >=
    config.free_threshold`` (a free label is a close second). The hold region is ``hold_scores >=
    region_threshold`` less the free points of the grade at hand. Order: grasps feasible for the maybe-free
    grade (they hold its hold region and touch no maybe-free point) by Chamfer distance to its hold region;
    then those feasible for the surely-free grade, by Chamfer distance; then the rest by (surely free points
    touched, Chamfer distance), so the first is the best compromise when no grasp is feasible
    (``Selection.keeps_free`` tells). A grasp holds a hold region when at least one contact point and
    ``config.min_hold_fraction`` of them are on it; within each of the first two groups, those with
    ``config.preferred_hold_fraction`` of their contact on it go first. The grades matter because the
    network often ranks a free part second where it is truly free (a rim, the far side of a spout):
    keeping those free too gained on the functional benchmark, while demanding it outright left nothing to
    hold on a mug whose whole wall is a close second for ``contain``.

    ``viewpoint`` (a single view's camera in the cloud's frame) adds the free parts of a guessed unseen
    side, the seen side mirrored about the object's middle: most failures on single views were fingers on
    a spout or rim the camera did not see. The guess only ever forbids, it never counts as held.

    ``hand_normals`` (K, M, 3): contact and free points touched count only where the hand faces the surface
    (``contact_regions``), as the functional benchmark's judge counts them.
    """
    if len(hand_points) == 0:
        raise SelectionError('no physically valid grasp to choose from')
    free_scores = np.zeros(len(object_points)) if free_scores is None else np.asarray(free_scores)
    masks = contact_regions(object_points, object_normals, hand_points, config, hand_normals)
    counts = masks.sum(axis=1)
    unseen = None if viewpoint is None else _unseen_side(object_points, object_normals, viewpoint)
    hands = (hand_points, hand_normals)
    sure = _task_grade(object_points, object_normals, hold_scores, free_scores >= region_threshold,
                       region_threshold, masks, counts, hands, config, unseen)
    if sure is None:
        raise SelectionError('the hold region is empty: no point scores a hold label')
    maybe = sure if config.free_threshold >= region_threshold else _task_grade(
        object_points, object_normals, hold_scores, free_scores >= config.free_threshold, region_threshold,
        masks, counts, hands, config, unseen)
    keeps_maybe = sure.feasible & (maybe.feasible if maybe is not None else False)
    chamfer = np.where(keeps_maybe, maybe.chamfer if maybe is not None else np.inf, sure.chamfer)
    hold_contacts = np.where(keeps_maybe, maybe.hold_contacts if maybe is not None else 0, sure.hold_contacts)
    mostly_held = hold_contacts >= config.preferred_hold_fraction * np.maximum(counts, 1)
    with_contact = _touching(counts, config)
    keys = np.lexsort((chamfer[with_contact], sure.touched[with_contact], ~mostly_held[with_contact],
                       ~keeps_maybe[with_contact], ~sure.feasible[with_contact]))
    return Selection(with_contact[keys], chamfer, counts, masks, sure.hold_mask, sure.hold_contacts,
                     sure.touched, sure.free_mask, 'task', sure.relaxed, sure.holds, sure.unseen_free,
                     keeps_maybe)


def keeps_task_when_refined(object_points: np.ndarray, object_normals: np.ndarray, hold_scores: np.ndarray,
                            free_scores: np.ndarray, region_threshold: float, hand_points: np.ndarray,
                            hand_normals: np.ndarray, config: SelectionConfig = SelectionConfig(),
                            viewpoint=None) -> np.ndarray:
    """(K,) bool: refined hands (K, M, 3) that hold mostly the hold parts and touch no free part.

    The ranking reads the sampled hands, which sink into the cloud and touch everything near them; after
    physics the refined hand rests on the surface, so contact counts where its skin faces the surface
    (``FACING_COS``) and at least ``REFINED_HOLD_FRACTION`` of it must be on the hold region, as the
    functional judge demands. The free check stays the ranking's (a finger pressed into a thin rim still
    blocks it).
    """
    strict = replace(config, mode='task', facing_cos=FACING_COS,
                     min_hold_fraction=max(config.min_hold_fraction, REFINED_HOLD_FRACTION))
    try:
        selection = select_task_grasp(object_points, object_normals, hold_scores, free_scores,
                                      region_threshold, hand_points, strict, viewpoint, hand_normals)
    except SelectionError:          # no facing contact at all, or nothing to hold: nothing keeps the task
        return np.zeros(len(hand_points), dtype=bool)
    return selection.holds & (selection.free_touched == 0)


@dataclass
class _Grade:
    """One grade of free parts: its regions and, per grasp, what it holds and touches."""

    free_mask: np.ndarray       # (N,) the free region
    hold_mask: np.ndarray       # (N,) the hold region, free points taken out
    relaxed: bool               # the hold region is the relaxed one
    chamfer: np.ndarray         # (K,) Chamfer distance from contact to hold region, inf without contact
    hold_contacts: np.ndarray   # (K,) contact points on the hold region
    holds: np.ndarray           # (K,) bool, enough contact on the hold region
    touched: np.ndarray         # (K,) free points within the margin of the hand
    unseen_free: int            # free points guessed on the unseen side

    @property
    def feasible(self) -> np.ndarray:
        """(K,) bool: holds the hold region and touches no free point."""
        return self.holds & (self.touched == 0)


def _task_grade(points, normals, hold_scores, free_mask, region_threshold, masks, counts, hands, config,
                unseen) -> '_Grade | None':
    """Return the hold region, contact on it and free points touched for one free region (None: no hold).

    ``hands``: (posed hand points, their normals or None).
    """
    # A point scored both held and free counts as free: blocking a free part is the worse mistake.
    hold_scores = np.where(free_mask, 0.0, hold_scores)
    relaxed = not (hold_scores >= region_threshold).any()
    hold_mask = hold_scores >= (RELAXED_HOLD_THRESHOLD if relaxed else region_threshold)
    if not hold_mask.any():
        return None
    chamfer = _chamfer_to(points, masks, counts, hold_mask, config)
    hold_contacts = (masks & hold_mask).sum(axis=1)
    holds = (hold_contacts >= 1) & (hold_contacts >= config.min_hold_fraction * counts)
    free_points, free_normals = _free_region(points, normals, free_mask, unseen)
    aligned_normals = None if config.free_check == 'distance' else free_normals
    hand_points, hand_normals = hands
    facing_normals = hand_normals if config.free_check == 'facing' else None
    touched = free_points_touched(free_points, hand_points, config.free_margin_m, aligned_normals,
                                  config.aligned_gamma, facing_normals, config.facing_cos)
    return _Grade(free_mask, hold_mask, relaxed, chamfer, hold_contacts, holds, touched,
                  len(free_points) - int(free_mask.sum()))


def hold_part_cloud(points: np.ndarray, hold_scores: np.ndarray, free_scores: np.ndarray | None,
                    region_threshold: float, max_share: float = HOLD_PART_MAX_SHARE,
                    min_points: int = HOLD_PART_MIN_POINTS) -> np.ndarray | None:
    """Return the points of a small hold part to sample extra candidates on, or None.

    The sampler learned whole objects, so its grasps of a mug seldom keep most of their contact on the
    handle; sampled on the handle's points alone, more of them do (and physics, on the whole object,
    rejects those that run into the body). The part is ``hold_part_mask``'s.
    """
    mask = hold_part_mask(hold_scores, free_scores, region_threshold, max_share, min_points)
    return None if mask is None else np.asarray(points)[mask]


def hold_part_mask(hold_scores: np.ndarray, free_scores: np.ndarray | None, region_threshold: float,
                   max_share: float = HOLD_PART_MAX_SHARE, min_points: int = HOLD_PART_MIN_POINTS):
    """Return the mask (N,) of the hold part worth sampling extra candidates on, or None.

    The hold part is the task rule's (``select_task_grasp``, surely-free grade): points scoring a hold label
    at ``region_threshold`` and no free label at it. Only a part of at least ``min_points`` and at most
    ``max_share`` of the cloud is worth it: a hold region that is most of the object (the body for "pour")
    is what the whole-cloud candidates already hold.
    """
    free = np.zeros(len(hold_scores)) if free_scores is None else np.asarray(free_scores)
    hold_region = (np.asarray(hold_scores) >= region_threshold) & ~(free >= region_threshold)
    count = int(hold_region.sum())
    if count < min_points or count > max_share * len(hold_region):
        return None
    return hold_region


def _unseen_side(points, normals, viewpoint) -> tuple:
    """Return ``mirrored_unseen_side`` of a single view; SelectionError when no camera can be there."""
    try:
        return mirrored_unseen_side(points, normals, viewpoint, UNSEEN_GAP_M)
    except ValueError as error:
        raise SelectionError(f'single view: {error} (is single_view right for this cloud?)') from error


def _free_region(points, normals, free_mask, unseen) -> tuple:
    """Return (points, normals) of the free region: the seen ones and, on a single view, the guessed ones.

    ``unseen`` is ``mirrored_unseen_side``'s (points, normals, source), None for a full cloud.
    """
    points, normals = np.asarray(points), np.asarray(normals)
    if unseen is None:
        return points[free_mask], normals[free_mask]
    mirrored, mirrored_normals, source = unseen
    guessed = free_mask[source]
    return (np.concatenate([points[free_mask], mirrored[guessed]]),
            np.concatenate([normals[free_mask], mirrored_normals[guessed]]))
