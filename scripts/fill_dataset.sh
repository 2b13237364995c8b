#!/usr/bin/env bash
# fill_dataset.sh [ROUNDS]: extend the grasp dataset towards 100 kept grasps per (hand, training object)
# pair, in ROUNDS rounds (default 1). Each round gives every pair one more shard, at the pair's own next
# unused seed (synthesize_grasps --new-seeds 1), so all pairs gain before any gets more, and pairs whose
# seeds ran ahead (Barrett) or lag need no seed bookkeeping. Per round, the cheapest kept grasps first:
# Robotiq-3F scissor grasps, Barrett (500 annealing steps), then Robotiq-3F, ShadowHand, Allegro and
# EZGripper flexion grasps (2000 steps). Pairs that already hold 100 are left out, and so are pairs whose
# candidates in that mode came out valid too rarely (--min-yield, judged after 64 tries of the config; 0.02
# for scissor grasps too: at 7 s a shard even 2 % is cheaper than flexion, dataset README).
# Interruptible: every finished shard stays; run it again and each pair goes on from its next unused seed.
#
# Env: WORKERS (default 2), OUT (default src/dexgrasp_dataset/data), INSTALL (default install/: a copy of
# the colcon install to run from, so that rebuilding the workspace does not change a long run's code),
# COMPILE (default 1: synthesize_grasps --compile, the energy through torch.compile; 0: eager torch).
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${1:-1}"
if [ $# -gt 1 ] || ! [[ "$rounds" =~ ^[1-9][0-9]*$ ]]; then
  echo "usage: scripts/fill_dataset.sh [ROUNDS]   (a whole number of rounds, at least 1; default 1)" >&2
  exit 2
fi
workers="${WORKERS:-2}"
out="${OUT:-src/dexgrasp_dataset/data}"
install="$(cd "${INSTALL:-install}" && pwd)"
set +u                                  # colcon's setup.sh reads unset variables
source scripts/env.sh --no-install
COLCON_CURRENT_PREFIX="$install" . "$install/setup.sh"
set -u
synthesize="$install/dexgrasp_dataset/lib/dexgrasp_dataset/synthesize_grasps"   # colcon isolated layout
compile=()
if [ "${COMPILE:-1}" = 1 ]; then compile=(--compile); fi
for round in $(seq "$rounds"); do
  echo "[fill_dataset] round $round of $rounds: scissor (Robotiq-3F), then flexion (Barrett, then others)" >&2
  # Hand points of the penetration term (SynthesisConfig.hand_point_subset): 'even' for Barrett and
  # Robotiq-3F, whose last finger links the old 'leading' subset never tested (kept grasps 2.5x and 1.4x);
  # 'leading' for ShadowHand (1.3x more kept than 'even' in two A/Bs) and for EZGripper and Allegro, where
  # both subsets are the same points (so their configs keep their tags). A/B in src/dexgrasp_dataset/README.md.
  OMP_NUM_THREADS=1 "$synthesize" --mode scissor --objects train --new-seeds 1 --batch-size 16 --steps 500 \
    --hand-point-subset even --fill-to 100 --min-yield 0.02 --workers "$workers" --out "$out" "${compile[@]}"
  # Barrett first: its kept grasps are the cheapest now (500 steps).
  OMP_NUM_THREADS=1 "$synthesize" --hands barrett --objects train --new-seeds 1 --batch-size 16 --steps 500 \
    --hand-point-subset even --fill-to 100 --min-yield 0.02 --workers "$workers" --out "$out" "${compile[@]}"
  # 2000 annealing steps for the hands that converge slowly (kept grasps per CPU-second: ShadowHand 2.0x,
  # Robotiq-3F 1.4x, Allegro 1.3x, EZGripper 0.9x but more diverse, against 500); Barrett keeps 500 (with
  # the 'even' subset 2000 steps give 1.5x the kept grasps in 3.4x the time).
  OMP_NUM_THREADS=1 "$synthesize" --hands robotiq_3finger --objects train \
    --new-seeds 1 --batch-size 16 --steps 2000 --hand-point-subset even \
    --fill-to 100 --min-yield 0.02 --workers "$workers" --out "$out" "${compile[@]}"
  OMP_NUM_THREADS=1 "$synthesize" --hands shadowhand allegro ezgripper --objects train \
    --new-seeds 1 --batch-size 16 --steps 2000 --hand-point-subset leading \
    --fill-to 100 --min-yield 0.02 --workers "$workers" --out "$out" "${compile[@]}"
done
