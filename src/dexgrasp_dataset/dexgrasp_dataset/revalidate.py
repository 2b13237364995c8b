"""``revalidate_dataset``: judge stored shards again with the current Physics Discriminator.

A shard's verdicts belong to the validator settings they were made with (``metadata['physics']``: the
protocol tag and a hash of every setting). When the validator changes, this command re-judges the shards
whose settings differ (or all, with ``--force``) and rewrites them in place, atomically, one shard at a
time: an interrupted run resumes where it stopped. The synthesized poses are kept as they are; only the
physics fields (``valid``, ``displacement_m``, ``physics_penetration_m``) and the metadata change. A
validated shard stores only the grasps that were valid, so re-judging can keep or drop them but not bring
back candidates that failed before: for those, synthesize the seed again (deterministic per seed).
"""
import argparse
from pathlib import Path
import sys

from dexgrasp_hands.grasp_set import GraspSet, read_metadata
from dexgrasp_hands.hand_specs import hand_spec

from .dataset import DEFAULT_ROOT, rebuild_index, shard_paths, write_shard
from .validation import PHYSICS_KEYS, validate, validator_settings


def stale_shards(root, settings: dict, hands=None, objects=None, force: bool = False) -> list:
    """Return the paths of the shards judged under other settings than ``settings``."""
    hands = None if hands is None else {hand_spec(hand).name for hand in hands}
    stale = []
    for shard_path in shard_paths(root):
        metadata = read_metadata(shard_path)
        if hands is not None and metadata['hand'] not in hands:
            continue
        if objects is not None and metadata['object'] not in objects:
            continue
        if force or metadata.get('physics') != settings:
            stale.append(shard_path)
    return stale


def revalidate_shard(root, shard_path: Path, settings: dict, validator=None) -> dict:
    """Re-judge one shard and rewrite it; return its new metadata."""
    metadata = read_metadata(shard_path)
    grasps = GraspSet.load(shard_path)
    extras = {key: value for key, value in grasps.extras.items() if key not in PHYSICS_KEYS}
    unjudged = GraspSet(grasps.hand, grasps.rotation, grasps.translation, grasps.theta, grasps.object_name,
                        grasps.frame_id, extras)
    judged = validate(unjudged, metadata['object'], validator)
    validated = bool(len(judged)) and bool(judged.extras['physics_validated'].all())
    metadata.update(validated=validated, physics=settings if validated else None,
                    n_valid=int(judged.extras['valid'].sum()) if validated else None,
                    n_valid_before=metadata.get('n_valid'))
    write_shard(root, judged, metadata)
    return metadata


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--root', type=Path, default=DEFAULT_ROOT, help='dataset root')
    parser.add_argument('--hands', nargs='+', default=None)
    parser.add_argument('--objects', nargs='+', default=None)
    parser.add_argument('--force', action='store_true', help='re-judge every shard, current or not')
    return parser


def main(argv=None) -> int:
    """Re-judge every stale shard under the root, with progress."""
    args = build_parser().parse_args(argv)
    from tqdm import tqdm
    settings = validator_settings()
    if settings is None:
        print('dexgrasp_physics is not installed: nothing to judge with', file=sys.stderr)
        return 2
    stale = stale_shards(args.root, settings, args.hands, args.objects, args.force)
    print(f'{len(stale)} shards to re-judge under {settings}', file=sys.stderr)
    before = after = 0
    with tqdm(stale, unit='shard') as bar:
        for shard_path in bar:
            metadata = revalidate_shard(args.root, shard_path, settings)
            before += metadata['n_valid_before'] or 0
            after += metadata['n_valid'] or 0
            bar.set_postfix_str(f"{metadata['hand']}/{metadata['object']}: "
                                f"{metadata['n_valid_before']} -> {metadata['n_valid']} valid")
    rebuild_index(args.root)
    print(f'valid grasps in the re-judged shards: {before} before, {after} now', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
