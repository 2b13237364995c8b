"""harvest_grasps: a training set from the sampler's own grasps, judged by the physics (issue 30).

Synthesis by optimisation (``synthesize_grasps``) makes 600-900 valid grasps per CPU-hour. The shipped
sampler proposes a grasp in milliseconds and the physics judges it in tens: on new shapes about a third
of its samples hold. Harvesting keeps those that hold (optionally only those no deeper than
``--max-penetration-mm``; training caps at ``MAX_TRAINING_PENETRATION_M`` anyway) and writes them as
validated shards of a dataset root in the dataset's own format, so that ``train_sampler
--extra-data-roots ROOT`` can fine-tune on shapes that synthesis never reached.
Each shard is one (hand, object, round): ``--n`` samples from a seed fixed by the names and the round, so
a rerun writes the same shards, and shards already on disk are skipped (the run resumes).

What it cannot do: teach grasps the sampler never proposes. A pair where no sample holds adds nothing
(the report counts them).
"""
from dataclasses import asdict, dataclass
import hashlib
import json
from pathlib import Path
import time

import numpy as np

from dexgrasp_hands.grasp_set import GraspSet
from dexgrasp_hands.hand_specs import HAND_NAMES, hand_spec
from dexgrasp_hands.objects import evaluation_only, named_objects

from .evaluation import SamplerSetup, _worker_evaluation

HARVEST_MODE = 'flexion'       # shard names as synthesis writes them; the config tag tells harvests apart


@dataclass(frozen=True)
class HarvestConfig:
    """What a harvested shard depends on (its tag is stored in each shard's metadata)."""

    checkpoint: str                  # the sampler's checkpoint file name and content hash
    sampler: str = 'ddim'
    steps: int = 10
    n_per_shard: int = 64
    cloud_points: int = 2048
    max_penetration_m: float | None = None     # None: keep every valid grasp

    @classmethod
    def of(cls, setup: SamplerSetup, n_per_shard: int, max_penetration_m: float | None = None):
        """Return the config of a harvest by ``setup``'s sampler (its one checkpoint, or the shipped one)."""
        checkpoint = setup.checkpoints[0] if setup.checkpoints else None
        return cls(checkpoint_identity(checkpoint), setup.kind, setup.steps, n_per_shard,
                   setup.points_per_object, max_penetration_m)

    def to_dict(self) -> dict:
        """Return plain data (the shards' ``configs/<tag>.json``)."""
        return dict(asdict(self), source='harvest_grasps')

    def tag(self) -> str:
        """Return the 12-hex tag that names this config in shard metadata."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:12]


def checkpoint_identity(path) -> str:
    """'<file name>@<sha256 prefix>': a harvest names the exact weights that proposed its grasps."""
    from .sampler import default_checkpoint
    path = Path(path) if path else default_checkpoint()
    return f'{path.name}@{hashlib.sha256(path.read_bytes()).hexdigest()[:12]}'


def harvest_jobs(hands, objects, rounds: int, first_round: int = 0) -> list:
    """Return (hand, object, round) of every shard, round-major: a stopped run has covered every pair.

    Rounds ``first_round`` to ``first_round + rounds - 1``: a harvest by a newer checkpoint into a root of its
    own starts after the rounds of the one before, so that no two shards share a seed.
    """
    return [(hand_spec(hand).name, name, r) for r in range(first_round, first_round + rounds)
            for hand in hands for name in objects]


def harvest_seed(hand: str, object_name: str, round_index: int) -> int:
    """Return one shard's sampling seed: fixed by the names, so a shard is the same wherever it runs."""
    from dexgrasp_dataset.synthesis import shard_seed
    return shard_seed(hand, object_name, 7919 + round_index)


def keep_shallow(judged: GraspSet, max_penetration_m: float | None) -> GraspSet:
    """Return the judged grasps, ``valid`` narrowed to those no deeper than ``max_penetration_m``.

    None keeps every valid grasp.
    """
    extras = dict(judged.extras)
    penetration = np.asarray(extras['physics_penetration_m'])
    if max_penetration_m is not None:
        extras['valid'] = np.asarray(extras['valid'], dtype=bool) & (penetration <= max_penetration_m)
    # load_dataset reads these synthesis fields; a harvested grasp has no optimisation energy to give
    n = len(judged)
    extras.setdefault('energy', np.full(n, np.nan, np.float32))
    extras.setdefault('contact_distance_m', np.full(n, np.nan, np.float32))
    extras.setdefault('penetration_m', penetration.astype(np.float32))
    return GraspSet(judged.hand, judged.rotation, judged.translation, judged.theta, judged.object_name,
                    'object', extras)


def harvest_shard(setup: SamplerSetup, config: HarvestConfig, job) -> tuple:
    """Sample and judge one shard (in this process or a Dask worker); return (job, GraspSet, metadata)."""
    from dexgrasp_dataset.synthesis import object_split
    from dexgrasp_dataset.validation import validate, validator_settings
    hand, object_name, round_index = job
    sample, judge, timings = _worker_evaluation(setup)
    started = time.perf_counter()
    grasps = sample(hand, object_name, config.n_per_shard, harvest_seed(hand, object_name, round_index))
    judged = keep_shallow(validate(grasps, object_name, judge), config.max_penetration_m)
    metadata = {'hand': hand, 'object': object_name, 'split': object_split(object_name),
                'seed': round_index, 'grasp_mode': HARVEST_MODE, 'n_tried': len(judged),
                'n_candidate_ok': len(judged), 'validated': True,
                'n_valid': int(judged.extras['valid'].sum()),
                'seconds': round(time.perf_counter() - started, 2), 'sampling_s': round(timings.pop(), 3),
                'config_tag': config.tag(), 'config': config.to_dict(), 'physics': validator_settings()}
    return job, judged, metadata


def harvest(root, setup: SamplerSetup, config: HarvestConfig, hands, objects, rounds: int,
            address: str | None = None, workers: int = 1, progress=None, first_round: int = 0) -> list:
    """Write every missing shard under ``root`` and rebuild its index; return the new shards' metadata.

    ``address``/``workers`` as ``dexgrasp_dataset.cluster.run_on_dask``; ``workers`` 1 with no address
    runs in this process.
    """
    from dexgrasp_dataset.dataset import rebuild_index, shard_done, write_shard
    reserved = evaluation_only(objects)
    if reserved:
        raise ValueError(f'{reserved} are kept for evaluation; a harvest is training data')
    root = Path(root)
    jobs = [job for job in harvest_jobs(hands, objects, rounds, first_round)
            if not shard_done(root, *job, HARVEST_MODE)]
    written = []

    def finished(outcome):
        _, grasps, metadata = outcome
        write_shard(root, grasps, metadata)
        written.append({k: v for k, v in metadata.items() if k != 'config'})
        if progress:
            progress(written[-1])
    if address is None and workers <= 1:
        for job in jobs:
            finished(harvest_shard(setup, config, job))
    else:
        from functools import partial
        from dexgrasp_dataset.cluster import run_on_dask
        run_on_dask(jobs, partial(harvest_shard, setup, config), finished, None, address, workers,
                    describe=lambda job: '/'.join(map(str, job)))
    if written or not (root / 'index.json').exists():
        root.mkdir(parents=True, exist_ok=True)
        rebuild_index(root)
    return written


def summary(root) -> str:
    """Markdown: harvested valid grasps per hand, and the pairs that gave none."""
    from dexgrasp_dataset.dataset import read_index
    shards = read_index(root)['shards']
    per_pair = {}
    for shard in shards:
        tried, valid = per_pair.get((shard['hand'], shard['object']), (0, 0))
        per_pair[(shard['hand'], shard['object'])] = tried + shard['n_tried'], valid + shard['n_valid']
    lines = ['| hand | pairs | samples | valid kept | yield % | pairs with none |',
             '|---|---|---|---|---|---|']
    for hand in HAND_NAMES:
        rows = {k: v for k, v in per_pair.items() if k[0] == hand}
        if not rows:
            continue
        tried = sum(t for t, _ in rows.values())
        valid = sum(v for _, v in rows.values())
        empty = sorted(name for (_, name), (_, v) in rows.items() if v == 0)
        lines.append(f'| {hand} | {len(rows)} | {tried} | {valid} | {100 * valid / max(tried, 1):.1f} | '
                     f'{len(empty)}{": " + ", ".join(empty) if empty else ""} |')
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    """Harvest from the command line; write the shards, the index and ``report.md``."""
    import argparse
    import sys
    from tqdm import tqdm
    from dexgrasp_dataset.cluster import SchedulerUnreachable, add_scheduler_argument, scheduler_address
    parser = argparse.ArgumentParser(prog='harvest_grasps', description=__doc__.split('\n')[0])
    parser.add_argument('--root', type=Path, required=True, help='dataset root to write the shards to')
    parser.add_argument('--checkpoint', default=None, help='default: the shipped checkpoint')
    parser.add_argument('--hands', nargs='+', default=list(HAND_NAMES))
    parser.add_argument('--objects', nargs='+', default=['wide-train'],
                        help="object names or sets ('wide-train', 'generated'); evaluation objects are "
                             'refused')
    parser.add_argument('--exclude', nargs='*', default=[], help='object names or sets to leave out')
    parser.add_argument('--n', type=int, default=64, help='samples per shard')
    parser.add_argument('--rounds', type=int, default=1, help='shards per (hand, object)')
    parser.add_argument('--first-round', type=int, default=0,
                        help='number of the first round (its seeds): past the rounds of an earlier harvest')
    parser.add_argument('--steps', type=int, default=10, help='DDIM steps')
    parser.add_argument('--max-penetration-mm', type=float, default=None,
                        help='keep only valid grasps no deeper than this (default: every valid grasp)')
    add_scheduler_argument(parser, 'serial', 'one shard after another in this process')
    parser.add_argument('--workers', type=int, default=2, help='Dask worker processes for --scheduler dask')
    args = parser.parse_args(argv)
    excluded = set(named_objects(args.exclude))
    objects = [name for name in named_objects(args.objects) if name not in excluded]
    checkpoint = str(Path(args.checkpoint).resolve()) if args.checkpoint else None
    setup = SamplerSetup((checkpoint,) if checkpoint else None, 'ddim', args.steps, 2048)
    depth = None if args.max_penetration_mm is None else args.max_penetration_mm / 1000
    config = HarvestConfig.of(setup, args.n, depth)
    from dexgrasp_dataset.dataset import shard_done
    jobs = harvest_jobs(args.hands, objects, args.rounds, args.first_round)
    bar = tqdm(total=len(jobs), unit='shard',
               initial=sum(shard_done(args.root, *job, HARVEST_MODE) for job in jobs))

    def progress(metadata):
        bar.set_postfix_str(f"{metadata['hand']}/{metadata['object']}: {metadata['n_valid']}/"
                            f"{metadata['n_tried']} kept")
        bar.update(1)
    serial = args.scheduler == 'serial'
    try:
        address = None if serial else scheduler_address(args.scheduler)
        harvest(args.root, setup, config, args.hands, objects, args.rounds, address,
                1 if serial else args.workers, progress, args.first_round)
    except (SchedulerUnreachable, ValueError) as error:
        print(error, file=sys.stderr)
        return 2
    bar.close()
    table = summary(args.root)
    (args.root / 'report.md').write_text(f'# harvest_grasps {" ".join(argv or sys.argv[1:])}\n\n{table}')
    print(table)
    print(f'wrote {args.root}/report.md')
    return 0


if __name__ == '__main__':
    import sys
    sys.exit(main())
