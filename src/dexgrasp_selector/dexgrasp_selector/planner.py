"""The plan behind PlanFunctionalGrasp: sample and segment in parallel, validate, select.

It talks to the three peer nodes only through ``call_async``; each wait is bounded by its stage's timeout
and never blocks the executor (the node runs a MultiThreadedExecutor and these calls come from reentrant
callback groups, so other threads deliver the responses). A missing or silent peer ends the plan with a
message that names the stage and the service.
"""
from collections import OrderedDict
from dataclasses import dataclass, field, replace
import hashlib
from importlib import import_module
import threading
import time
import uuid

import numpy as np
from scipy.spatial import cKDTree
import torch
from dexgrasp_msgs.msg import Grasp, GraspArray
from dexgrasp_msgs.srv import SampleGrasps, SegmentAffordance, ValidateGrasps

from dexgrasp_hands.cloud_msgs import cloud_to_fields, cloud_to_xyz, CloudError, xyz_to_cloud
from dexgrasp_hands.grasp_msgs import GraspMessageError, msg_to_grasp_set
from dexgrasp_hands.hand_model import HandModel
from dexgrasp_hands.hand_specs import hand_spec, UnknownHand
from .selection import hold_part_cloud, HOLD_SAMPLING_SHARE, keeps_task_when_refined, RECHECK_LOOK_PAST, \
    RECHECK_REFINED, select_functional_grasp, select_task_grasp, SelectionConfig, SelectionError

STAGES = ('sample', 'segment', 'validate', 'select')
POLL_S = 0.1        # how often a waiting plan looks at the graph (server count, cancel)
NORMALS_KEPT = 8            # clouds whose normals the planner keeps (concurrent plans on other clouds)
HANDSHAKE_RESEND_S = 2.0    # a handshake request unanswered this long is sent again


class PlanError(Exception):
    """A plan that cannot finish; ``stage`` is where it stopped."""

    def __init__(self, stage: str, message: str):
        """Remember the stage with the message."""
        super().__init__(f'{stage}: {message}')
        self.stage = stage


@dataclass
class PlanSettings:
    """Timeouts, limits and thresholds of a plan (node parameters)."""

    default_hand: str = 'allegro'
    default_candidates: int = 256
    max_candidates: int = 1024
    sample_timeout_s: float = 30.0
    validate_timeout_s: float = 120.0
    segment_timeout_s: float = 30.0
    service_wait_s: float = 10.0            # DDS discovery of a peer can take seconds on a loaded machine
    max_plans_in_flight: int = 4            # one more is refused at once ("busy"); < the executor's threads
    peer_lost_s: float = 0.25               # a stage fails once its service has had no server for this long
    affordance_threshold: float = -1.0       # < 0: the threshold the affordance node reports
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    validation: str = 'best_first'          # or 'all': every sampled grasp through physics, then select
    validate_batch: int = 8                 # best-first: grasps per ValidateGrasps call
    best_first_k: int = 1                   # best-first: stop once this many are valid
    max_validated: int = 256                # best-first: give up after validating this many
    hold_sampling: float = HOLD_SAMPLING_SHARE   # best-first, task mode: share sampled on a small hold part
    recheck_refined: bool = RECHECK_REFINED     # task mode: valid grasps that keep the task refined first
    recheck_look_past: int = RECHECK_LOOK_PAST  # best-first, with it: validated past the first valid batch
    viewpoint: tuple | None = None          # a single view's camera in the cloud's frame (normals face it)


@dataclass
class PlanResult:
    """What a successful plan returns (converted to the service response / action result by the node)."""

    best: Grasp
    candidates: GraspArray
    affordance_map: object
    timings: dict
    message: str
    contact_points: np.ndarray = None        # object points in the best grasp's contact region


VALIDATION_MODES = ('best_first', 'all')


def best_first(order, validate, batch: int, k: int, max_validated: int, between=lambda: None,
               keeps_task=None, look_past: int = 0) -> list:
    """Validate candidates in ``order`` (best first), ``batch`` at a time, until ``k`` are valid.

    ``validate(indices)`` returns their Grasp messages with verdicts; ``between()`` runs between batches
    (a cancel check). With ``keeps_task(valid grasps) -> bools`` the search also goes on past the batch
    where ``k`` were valid, by at most ``look_past`` candidates, until ``k`` of them keep the task (0: it
    stops where it would without). Returns every grasp validated, in the order validated.
    """
    checked, valid_count, keeping, stop_at = [], 0, 0, None
    order = list(order)[:max_validated]
    for start in range(0, len(order), batch):
        if stop_at is not None and start >= stop_at:
            break
        if start:
            between()
        verdicts = validate(order[start:start + batch])
        checked += verdicts
        valid = [grasp for grasp in verdicts if grasp.quality.physics_valid]
        valid_count += len(valid)
        if keeps_task is not None and valid:
            keeping += int(np.count_nonzero(keeps_task(valid)))
        if (keeping if keeps_task is not None else valid_count) >= k:
            break
        if stop_at is None and valid_count >= k:
            stop_at = start + batch + look_past
    return checked


class Planner:
    """Run plans against the peers' service clients; thread-safe, one plan per calling thread."""

    def __init__(self, clients: dict, settings: PlanSettings, logger, renew_client=None, count_servers=None,
                 cancel_call=None):
        """Take the sample/validate/segment clients (rclpy service clients) and the settings.

        ``renew_client(stage)`` returns a fresh client for a stage; ``count_servers(service)`` says how many
        servers the graph lists. When that count changes during a wait (a peer died or came back, and DDS
        still listed the dead one when the request left), the request is sent again on a fresh client:
        every stage is a pure function of its request, so a repeat is harmless. ``cancel_call(service,
        call_id)`` tells a server that a validation the plan gave up on (timeout, cancel, a lost peer) is not
        wanted any more, so the next plans do not queue behind it.
        """
        self.clients = clients
        self.renew_client = renew_client
        self.count_servers = count_servers
        self.cancel_call = cancel_call
        self.settings = settings
        self.logger = logger
        self._hand_models = {}
        self._hand_lock = threading.Lock()
        self._normals_kept = OrderedDict()       # (cloud hash, viewpoint) -> normals, see _normals
        self._normals_lock = threading.Lock()
        # Open3D (the normals) takes over a second to import: loaded beside the node's start-up, so the node
        # serves sooner and the first plan finds it loaded (a plan that comes earlier waits for the import).
        threading.Thread(target=import_module, args=('dexgrasp_hands.objects',), name='import-normals',
                         daemon=True).start()
        self._admission_lock = threading.Lock()
        self._in_flight = 0
        self._stopping = ''             # why every plan ends now (the node is shutting down), or ''
        self._handshakes = {}           # stage -> (client, generation) whose answers are known to arrive
        self._generations = {}          # stage -> how often its server count changed
        if count_servers is not None:
            threading.Thread(target=self._watch_servers, name='watch-peer-servers', daemon=True).start()

    # ------------------------------------------------------------------ checks
    def check_request(self, cloud, affordance: str, hand: str, num_candidates: int):
        """Return (hand name, candidate count, points) or raise PlanError('request', ...)."""
        if not affordance or not affordance.strip():
            raise PlanError('request', 'affordance text is empty; say what the grasp is for, e.g. "pour"')
        try:
            hand_name = hand_spec(hand or self.settings.default_hand).name
        except UnknownHand as error:
            raise PlanError('request', str(error)) from error
        count = num_candidates or self.settings.default_candidates
        if not 1 <= count <= self.settings.max_candidates:
            limit = self.settings.max_candidates
            raise PlanError('request', f'num_candidates {count} is out of range 1..{limit} '
                                       '(parameter max_candidates)')
        try:
            points = cloud_to_xyz(cloud)
        except CloudError as error:
            raise PlanError('request', f'object cloud: {error}') from error
        return hand_name, count, points

    # ------------------------------------------------------------------ the plan
    def plan(self, request_id: str, cloud, mesh, affordance: str, hand: str, num_candidates: int, seed: int,
             report=lambda stage, progress: None, cancelled=lambda: False) -> PlanResult:
        """Run the whole plan; raise PlanError naming the stage that failed.

        Admission is bounded: while ``settings.max_plans_in_flight`` plans run, one more is refused at once
        (stage 'busy') instead of queueing. A running plan holds its caller's executor thread while it waits
        for the peers, so the bound stays below the executor's thread count: the threads left over deliver
        the peers' answers (without it, 8 plans on 8 threads waited for answers nobody could deliver).
        """
        self._admit()
        try:
            return self._plan(request_id, cloud, mesh, affordance, hand, num_candidates, seed, report,
                              cancelled)
        finally:
            with self._admission_lock:
                self._in_flight -= 1

    def stop(self, reason: str, wait_s: float = 1.0) -> int:
        """End every running plan with ``reason`` (stage 'shutdown') and refuse new ones.

        A waiting plan notices within POLL_S, abandons its peer call (a validation is cancelled) and answers:
        a service caller gets the reason, an action goal is aborted with it. Waits up to ``wait_s`` for them
        to finish; returns how many are still running.
        """
        with self._admission_lock:
            self._stopping = reason
        deadline = time.monotonic() + wait_s
        while self.in_flight() and time.monotonic() < deadline:
            time.sleep(POLL_S / 2)
        return self.in_flight()

    def _admit(self) -> None:
        with self._admission_lock:
            if self._stopping:
                raise PlanError('shutdown', self._stopping)
            limit = self.settings.max_plans_in_flight
            if self._in_flight >= limit:
                raise PlanError('busy', f'{self._in_flight} plans in flight, at most {limit} (parameter '
                                        'max_plans_in_flight); try again when one has finished')
            self._in_flight += 1

    def in_flight(self) -> int:
        """How many plans are running now."""
        with self._admission_lock:
            return self._in_flight

    def _plan(self, request_id, cloud, mesh, affordance, hand, num_candidates, seed, report, cancelled):
        hand_name, count, points = self.check_request(cloud, affordance, hand, num_candidates)
        timings = {}
        started = time.monotonic()
        report('sample', 0.05)
        sample_call = self._call('sample', SampleGrasps.Request(
            request_id=request_id, cloud=cloud, hand=hand_name, num_grasps=count, seed=seed))
        segment_call = self._call('segment', SegmentAffordance.Request(cloud=cloud, text=affordance))
        sampled = self._wait(sample_call, self.settings.sample_timeout_s, cancelled)
        timings['sample'] = time.monotonic() - started
        self._stop_if(cancelled)
        best_first = self.settings.validation == 'best_first'
        if best_first:          # the ranking needs the affordance map before any physics
            segmented = self._wait_segment(segment_call, started, timings, report, cancelled)
            sampled = self._with_hold_part_grasps(request_id, cloud, points, sampled, segmented.map,
                                                  hand_name, count, seed, cancelled, timings)
        report('validate', 0.35)
        validate_started = time.monotonic()
        if best_first:
            validated = self._validate_best_first(cloud, mesh, sampled, hand_name, points, segmented.map,
                                                  cancelled)
        else:
            request = self._validate_request(cloud, mesh, sampled.grasps)
            validated = self._wait(self._call('validate', request), self.settings.validate_timeout_s,
                                   cancelled).grasps
        timings['validate'] = time.monotonic() - validate_started
        self._stop_if(cancelled)
        if not best_first:
            segmented = self._wait_segment(segment_call, started, timings, report, cancelled)
        report('select', 0.9)
        select_started = time.monotonic()
        result = self._select(hand_name, points, validated, segmented.map, count)
        result.message += (f'; validated {len(validated.grasps)} of {count} '
                           f'({self.settings.validation.replace("_", "-")})')
        timings['select'] = time.monotonic() - select_started
        timings['total'] = time.monotonic() - started
        result.timings = timings
        return result

    def _with_hold_part_grasps(self, request_id, cloud, points, sampled, affordance_map, hand_name, count,
                               seed, cancelled, timings):
        """Replace the last ``hold_sampling`` share of the candidates by grasps sampled on a small hold part.

        The sampler learned whole objects: few of its grasps of a mug keep most of their contact on the
        handle. Sampled on the handle's points alone, more do (physics, on the whole object, rejects those
        that run into the body); a hold part that is most of the object gets nothing extra
        (``selection.hold_part_cloud``). Returns ``sampled`` unchanged when there is no such part.
        """
        extra = int(round(self.settings.hold_sampling * count))
        if extra == 0 or self.settings.selection.mode != 'task':
            return sampled
        fields = _fields_on(points, affordance_map)
        if 'hold' not in fields:
            return sampled
        part = hold_part_cloud(points, fields['hold'], fields.get('free'), affordance_map.task_threshold)
        if part is None:
            return sampled
        started = time.monotonic()
        call = self._call('sample', SampleGrasps.Request(
            request_id=request_id, cloud=xyz_to_cloud(part, cloud.header), hand=hand_name, num_grasps=extra,
            seed=seed + 1 if seed >= 0 else seed))     # negative: random, as the request's
        on_part = self._wait(call, self.settings.sample_timeout_s, cancelled).grasps.grasps
        timings['sample_hold_part'] = time.monotonic() - started
        kept = list(sampled.grasps.grasps[:count - extra])
        for offset, grasp in enumerate(on_part):
            grasp.id = count - extra + offset          # ids stay unique within the plan
        sampled.grasps.grasps = kept + list(on_part)
        return sampled

    def _wait_segment(self, segment_call, started, timings, report, cancelled):
        report('segment', 0.3)
        segmented = self._wait(segment_call, self.settings.segment_timeout_s, cancelled)
        # Ran beside sampling, so it is timed from the start (to now, when it was sent again).
        timings['segment'] = (segment_call.done_at or time.monotonic()) - started
        return segmented

    def _validate_best_first(self, cloud, mesh, sampled, hand_name: str, points: np.ndarray, affordance_map,
                             cancelled) -> GraspArray:
        """Validate the sampled grasps best first; return every grasp validated (verdicts filled).

        The selection rule ranks them before any physics; they go through physics in that order, a batch at
        a time, until ``best_first_k`` are valid.
        """
        order = self._selection(hand_name, points, list(sampled.grasps.grasps), sampled.grasps.header,
                                affordance_map).order

        def validate(batch):
            grasps = GraspArray(header=sampled.grasps.header, request_id=sampled.grasps.request_id,
                                grasps=[sampled.grasps.grasps[i] for i in batch])
            return self._wait(self._call('validate', self._validate_request(cloud, mesh, grasps)),
                              self.settings.validate_timeout_s, cancelled).grasps.grasps

        keeps_task = None
        if self._rechecks():
            keeps_task = lambda valid: self._keeps_task(  # noqa: E731
                hand_name, points, valid, sampled.grasps.header, affordance_map)
        checked = best_first(order, validate, self.settings.validate_batch, self.settings.best_first_k,
                             self.settings.max_validated, lambda: self._stop_if(cancelled), keeps_task,
                             self.settings.recheck_look_past)
        return GraspArray(header=sampled.grasps.header, request_id=sampled.grasps.request_id, grasps=checked)

    def _validate_request(self, cloud, mesh, grasps: GraspArray) -> ValidateGrasps.Request:
        """Return a validation request physics stops once this plan stops waiting (timeout, cancel by id)."""
        return ValidateGrasps.Request(cloud=cloud, mesh=mesh, grasps=grasps, call_id=uuid.uuid4().hex,
                                      timeout_s=float(self.settings.validate_timeout_s))

    def _posed(self, hand_name: str, grasps: list, header) -> tuple:
        """(hand surface points, outward normals), (K, M, 3) each, of grasp messages."""
        model = self._hand_model(hand_name)
        try:
            grasp_set = msg_to_grasp_set(GraspArray(header=header, grasps=grasps), model.joint_names)
        except GraspMessageError as error:
            raise PlanError('select', f'unreadable grasps: {error}') from error
        with torch.no_grad():
            hand = model.surface_cloud(model.config_from_grasp_set(grasp_set))
        return hand.points.numpy(), hand.normals.numpy()

    def _rechecks(self) -> bool:
        return self.settings.recheck_refined and self.settings.selection.mode == 'task'

    def _keeps_task(self, hand_name: str, points: np.ndarray, grasps: list, header, affordance_map,
                    posed: tuple | None = None):
        """(K,) bool: validated (refined) grasps that still keep the task (``keeps_task_when_refined``).

        ``posed``: the grasps' ``_posed`` hands when the caller has them already.
        """
        fields = _fields_on(points, affordance_map)
        if 'hold' not in fields:
            return np.zeros(len(grasps), dtype=bool)
        hand_points, hand_normals = posed or self._posed(hand_name, grasps, header)
        return keeps_task_when_refined(points, self._normals(points), fields['hold'], fields.get('free'),
                                       affordance_map.task_threshold, hand_points, hand_normals,
                                       self.settings.selection, self.settings.viewpoint)

    def _selection(self, hand_name: str, points: np.ndarray, grasps: list, header, affordance_map,
                   posed: tuple | None = None):
        """Run the selection rule (task or paper, from the settings) over posed grasp messages.

        ``posed``: the grasps' ``_posed`` hands when the caller has them already.
        """
        # contact where the hand faces the surface
        hand_points, hand_normals = posed or self._posed(hand_name, grasps, header)
        fields = _fields_on(points, affordance_map)
        threshold = self.settings.affordance_threshold
        threshold = affordance_map.threshold if threshold < 0 else threshold
        config = self.settings.selection
        normals = self._normals(points)
        try:
            if config.mode == 'task':
                if 'hold' not in fields:
                    raise SelectionError('the affordance map has no "hold" field (an affordance node older '
                                         'than task semantics?); set selection_mode to paper')
                return select_task_grasp(points, normals, fields['hold'], fields.get('free'),
                                         affordance_map.task_threshold, hand_points, config,
                                         self.settings.viewpoint, hand_normals)
            return select_functional_grasp(points, normals, fields['score'], threshold, hand_points, config,
                                           hand_normals)
        except SelectionError as error:
            raise PlanError('select', str(error)) from error

    def _normals(self, points: np.ndarray) -> np.ndarray:
        """Return the cloud's normals, estimated once per cloud and viewpoint (kept for NORMALS_KEPT clouds).

        A plan asks twice, to rank the candidates and to choose among the valid ones; one estimate took 0.3 s
        for 2048 points and 1.2 s for 8192 on the loaded 2-core machine, most of the select stage.
        """
        from dexgrasp_hands.objects import estimate_normals      # loaded at start (Planner.__init__)
        viewpoint = self.settings.viewpoint
        digest = hashlib.sha1(np.ascontiguousarray(points).tobytes()).hexdigest()
        key = (digest, points.shape, points.dtype.str,
               None if viewpoint is None else tuple(float(v) for v in viewpoint))
        with self._normals_lock:
            if key in self._normals_kept:
                self._normals_kept.move_to_end(key)
                return self._normals_kept[key].copy()
        normals = estimate_normals(points, viewpoint=viewpoint)
        with self._normals_lock:
            self._normals_kept[key] = normals
            while len(self._normals_kept) > NORMALS_KEPT:
                self._normals_kept.popitem(last=False)
        return normals.copy()

    def _select(self, hand_name: str, points: np.ndarray, validated: GraspArray, affordance_map,
                sampled_count: int) -> PlanResult:
        valid = [g for g in validated.grasps if g.quality.physics_valid]
        if not valid:
            reasons = _count_reasons(validated.grasps)
            raise PlanError('select', f'none of the {len(validated.grasps)} validated grasps passed the '
                                      f'physics test ({reasons})')
        config = self.settings.selection
        posed = self._posed(hand_name, valid, validated.header)     # once, for the rule and the check
        selection = self._selection(hand_name, points, valid, validated.header, affordance_map, posed)
        ranked = GraspArray(header=validated.header, request_id=validated.request_id)
        recheck_note = ''
        if self._rechecks():     # the rule reads the refined hands loosely: those that keep the task go first
            keeps = self._keeps_task(hand_name, points, valid, validated.header, affordance_map, posed)
            order = [k for k in selection.order if keeps[k]] + [k for k in selection.order if not keeps[k]]
            selection = replace(selection, order=np.asarray(order))
            recheck_note = (f'; after physics {int(keeps.sum())} of {len(valid)} valid grasps still hold '
                            'mostly the hold parts with the free parts free' +
                            ('' if keeps.any() else ' (none: the best compromise)'))
        for k in selection.order:
            grasp = valid[k]
            distance = float(np.sqrt(selection.chamfer_m2[k]))
            grasp.quality.affordance_checked = True
            grasp.quality.affordance_distance_m = distance
            grasp.quality.contact_points = int(selection.contact_points[k])
            if selection.mode == 'task':
                grasp.quality.hold_contact_points = int(selection.hold_contacts[k])
                grasp.quality.free_points_touched = int(selection.free_touched[k])
            grasp.quality.score = float(np.exp(-distance / 0.02))
            ranked.grasps.append(grasp)
        best = ranked.grasps[0]
        message = (f'chose grasp {best.id} of {len(valid)} valid ({sampled_count} sampled) for '
                   f'{_understood(affordance_map, config.mode)}: {best.quality.contact_points} contact '
                   'points, '
                   f'distance to the {"hold" if selection.mode == "task" else "affordance"} region '
                   f'{best.quality.affordance_distance_m * 1000:.1f} mm')
        if selection.mode == 'task':
            message += _free_note(selection, bool(affordance_map.free_labels)) + recheck_note
        return PlanResult(best, ranked, affordance_map, {}, message,
                          points[selection.contact_masks[selection.best]])

    # ------------------------------------------------------------------ peers
    def _call(self, stage: str, request):
        client = self.clients[stage]
        deadline = time.monotonic() + self.settings.service_wait_s
        while not client.service_is_ready():        # in steps, so that a stopping node need not wait
            self._stop_if(lambda: False)
            if time.monotonic() >= deadline:
                raise PlanError(stage, f'service {client.srv_name} is not available (is its node running?)')
            client.wait_for_service(timeout_sec=POLL_S)
        servers = self._server_count(client)
        self._handshake(stage, client, servers, type(request))
        return _PendingCall(stage, client, request, servers)

    def _handshake(self, stage: str, client, servers: int, request_type) -> None:
        """Before a client's first request to a server (set), make sure answers come back.

        Fast DDS drops an answer whose reader the server has not matched within 100 ms
        (ros2/rmw_fastrtps#390): right after a peer (re)starts, ``service_is_ready()`` is true, the request
        arrives, and the answer is lost, so the stage waited out its whole timeout. An empty request (every
        peer refuses it at once) is sent until one is answered, for at most ``service_wait_s``; then the real
        request goes. A server set is new when the client is, or when the watcher saw the count change.
        A server that goes away meanwhile fails the stage as in ``_wait`` (a busy server answers the probe
        only when it is free, and may die first).
        """
        with self._admission_lock:
            key = (id(client), self._generations.get(stage, 0))
            if self._handshakes.get(stage) == key:
                return
        deadline = time.monotonic() + max(self.settings.service_wait_s, HANDSHAKE_RESEND_S)
        lost_since = None
        while time.monotonic() < deadline:
            self._stop_if(lambda: False)
            probe = _PendingCall(stage, client, request_type(), servers)
            resend_at = time.monotonic() + HANDSHAKE_RESEND_S
            while not probe.event.wait(POLL_S) and time.monotonic() < resend_at:
                try:
                    lost_since = self._lost_since(stage, client, lost_since)
                except PlanError:
                    client.remove_pending_request(probe.future)
                    raise
            if probe.event.is_set():
                with self._admission_lock:
                    self._handshakes[stage] = key
                return
            client.remove_pending_request(probe.future)

    def _lost_since(self, stage: str, client, lost_since: float | None) -> float | None:
        """Return since when ``client``'s service has had no server (None: it has one now).

        Raises PlanError once that has lasted ``settings.peer_lost_s``.
        """
        if self._server_count(client) != 0:
            return None
        now = time.monotonic()
        lost_since = now if lost_since is None else lost_since
        if now - lost_since >= self.settings.peer_lost_s:
            raise PlanError(stage, f'{client.srv_name} went away while the request was pending (its node '
                                   f'stopped or died); no server for {now - lost_since:.1f} s (parameter '
                                   'peer_lost_s)')
        return lost_since

    def _wait(self, call: '_PendingCall', timeout_s: float, cancelled=lambda: False):
        """Wait for a stage's answer; raise PlanError on timeout, cancel, refusal, or a vanished service.

        The graph's server count is polled every ``POLL_S``: a service that has had no server for
        ``settings.peer_lost_s`` (its node stopped; a SIGKILLed node only once DDS drops it) fails the stage
        at once instead of after its timeout; a changed count sends the request again.
        """
        deadline = time.monotonic() + timeout_s
        lost_since = None
        while not call.event.wait(min(POLL_S, max(0.0, deadline - time.monotonic()))):
            now = time.monotonic()
            if now >= deadline:
                self._abandon(call)
                raise PlanError(call.stage, f'no answer from {call.client.srv_name} within {timeout_s:.1f} s '
                                            f'(parameter {call.stage}_timeout_s)')
            if cancelled():
                self._abandon(call)
                raise PlanError('cancel', f'the goal was cancelled while waiting for {call.client.srv_name}')
            if self._stopping:
                self._abandon(call)
                raise PlanError('shutdown', f'{self._stopping} (while waiting for {call.client.srv_name})')
            try:
                lost_since = self._lost_since(call.stage, call.client, lost_since)
            except PlanError:
                self._abandon(call)
                raise
            servers = self._server_count(call.client)
            if lost_since is None and servers != call.servers and servers > 0:
                self.logger.info(f'{call.client.srv_name}: {call.servers} -> {servers} servers; '
                                 'sending again')
                call.client.remove_pending_request(call.future)
                client = self._renew(call.stage, call.client)
                self._handshake(call.stage, client, servers, type(call.request))
                call = _PendingCall(call.stage, client, call.request, servers)
        response = call.future.result()
        if response is None:
            raise PlanError(call.stage, f'{call.client.srv_name} failed: {call.future.exception()}')
        if not response.success:
            raise PlanError(call.stage, f'{call.client.srv_name} refused: {response.message}')
        return response

    def _abandon(self, call: '_PendingCall') -> None:
        call.client.remove_pending_request(call.future)
        call_id = getattr(call.request, 'call_id', '')
        if call_id and self.cancel_call is not None:
            self.cancel_call(call.client.srv_name, call_id)
        self._renew(call.stage, call.client)

    def _watch_servers(self) -> None:
        """Count each stage's servers every POLL_S; a change (a peer died or came up) is a new generation."""
        counts = {}
        while True:
            try:
                current = {stage: self._server_count(client) for stage, client in list(self.clients.items())}
            except Exception:  # the node is shutting down
                return
            with self._admission_lock:
                for stage, count in current.items():
                    if counts.get(stage) != count:
                        self._generations[stage] = self._generations.get(stage, 0) + 1
            counts = current
            time.sleep(POLL_S)

    def _server_count(self, client) -> int:
        return self.count_servers(client.srv_name) if self.count_servers else -1

    def _renew(self, stage: str, client):
        """Replace a stage's client and return the one to use now.

        A client that lost its server mid-request can keep sending into the void.
        """
        if self.renew_client is not None and self.clients.get(stage) is client:
            self.clients[stage] = self.renew_client(stage)
        return self.clients[stage]

    def _hand_model(self, hand_name: str) -> HandModel:
        with self._hand_lock:
            if hand_name not in self._hand_models:
                self._hand_models[hand_name] = HandModel(hand_name, n_surface_points=512)
            return self._hand_models[hand_name]

    def _stop_if(self, cancelled) -> None:
        if cancelled():
            raise PlanError('cancel', 'the goal was cancelled')
        if self._stopping:
            raise PlanError('shutdown', self._stopping)


class _PendingCall:
    """A call_async future with an event that fires on completion (from another executor thread)."""

    def __init__(self, stage: str, client, request, servers: int):
        self.stage, self.client, self.request, self.servers = stage, client, request, servers
        self.event = threading.Event()
        self.done_at = None
        self.future = client.call_async(request)
        self.future.add_done_callback(self._done)

    def _done(self, _future) -> None:
        self.done_at = time.monotonic()
        self.event.set()


def _count_reasons(grasps) -> str:
    reasons = {}
    for grasp in grasps:
        unchecked = 'not checked' if not grasp.quality.physics_checked else 'failed'
        reason = grasp.quality.failure_reason or unchecked
        reasons[reason] = reasons.get(reason, 0) + 1
    return ', '.join(f'{n} {reason}' for reason, n in sorted(reasons.items(), key=lambda item: -item[1]))


def _understood(affordance_map, mode: str) -> str:
    if mode == 'task' and affordance_map.task:
        return f'task {affordance_map.task} (similarity {affordance_map.task_similarity:.2f})'
    return f'affordance {affordance_map.label!r}'


def _free_note(selection, task_keeps_parts_free: bool) -> str:
    if selection.hold_relaxed:
        relaxed = replace(selection, hold_relaxed=False)
        return ('; no point has a hold label as its most likely label, so the hold region is the points '
                'where one is at least half as likely' + _free_note(relaxed, task_keeps_parts_free))
    if not task_keeps_parts_free:
        return '; the task keeps nothing free'
    if not selection.free_mask.any():
        return ('; the task keeps parts free, but no point of the cloud has a free label as its most likely '
                'label: nothing is surely free')
    best = selection.best
    if selection.keeps_free and not selection.holds[best]:
        return (f'; keeps the free parts free, but NO candidate that does holds the hold parts: the chosen '
                f'one has {int(selection.hold_contacts[best])} of '
                f'{int(selection.contact_points[best])} contact points there (sample more candidates)')
    unseen = (f'; {selection.unseen_free} free points guessed on the unseen side' if selection.unseen_free
              else '')
    if selection.keeps_free:
        maybe = selection.keeps_maybe_free is not None and bool(selection.keeps_maybe_free[best])
        return (f'; keeps the free parts free{", the maybe-free ones too" if maybe else ""} '
                f'({selection.feasible} of {len(selection.contact_points)} do{unseen})')
    touched = int(selection.free_touched[selection.best])
    return (f'; NO candidate keeps the free parts free: best compromise touches {touched} free points '
            f'(sample more candidates{unseen})')


def _fields_on(points: np.ndarray, affordance_map) -> dict:
    """Return the map's per-point fields (score, hold, free) on the request's points.

    A downsampled map is carried over by nearest neighbour.
    """
    fields = cloud_to_fields(affordance_map.cloud)
    if 'score' not in fields or len(fields['score']) == 0:
        raise PlanError('segment', 'affordance map cloud has no "score" field or no points')
    map_points = np.stack([fields['x'], fields['y'], fields['z']], axis=-1).astype(np.float32)
    values = {name: np.asarray(fields[name], dtype=np.float32) for name in ('score', 'hold', 'free')
              if name in fields}
    if len(map_points) == len(points) and np.allclose(map_points, points, atol=1e-6):
        return values
    _, nearest = cKDTree(map_points).query(points)
    return {name: value[nearest] for name, value in values.items()}
