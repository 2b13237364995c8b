"""``migrate_dataset``: rewrite a dataset root of version 1 as version 2, in place, resumable.

Version 1 stored every candidate of a shard as float64 arrays with its metadata in a ``.json`` beside the
``.npz``; version 2 keeps a validated shard's valid grasps only, packed as float32 rows with the metadata
inside the file (``dexgrasp_dataset.dataset``). One shard at a time, each written atomically; the index is
rebuilt at the end. The grasps training loads stay the same (check with ``dataset_report`` before and after).
"""
import argparse
from pathlib import Path
import sys

from .dataset import DEFAULT_ROOT, legacy_shards, migrate_shard, rebuild_index


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--root', type=Path, default=DEFAULT_ROOT, help='dataset root')
    return parser


def main(argv=None) -> int:
    """Migrate every version 1 shard under the root, with progress, then rebuild the index."""
    args = build_parser().parse_args(argv)
    from tqdm import tqdm
    legacy = legacy_shards(args.root)
    print(f'{len(legacy)} version 1 shards to migrate under {args.root}', file=sys.stderr)
    stored = kept = 0
    with tqdm(legacy, unit='shard') as bar:
        for metadata_path in bar:
            metadata = migrate_shard(args.root, metadata_path)
            stored += int(metadata['n_tried'])
            kept += int(metadata['n_valid'] or 0) if metadata['validated'] else int(metadata['n_tried'])
    index = rebuild_index(args.root)
    print(f'{len(index["shards"])} shards in the index; the migrated ones held {stored} candidates and now '
          f'store {kept}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
