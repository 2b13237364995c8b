#!/bin/bash
# Tables 1 and 2 of docs/results.md at an equal budget: train every row, evaluate it, then lay out the tables.
#
#   bash scripts/reproduce_tables.sh [RUN_DIR] [ITERATIONS]      (defaults: out/tables, 2000)
#
# Every model (each of the five per-hand baseline models too) trains ITERATIONS iterations at batch 64 on one
# CPU thread on the committed dataset; rows use the EMA weights. Each step is skipped when its output exists,
# so an interrupted run resumes where it stopped. At 2000 iterations the whole run takes about two hours of
# one core of this project's CPU machine (7-8 min per training, 2-13 min per evaluation).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh >/dev/null
export OMP_NUM_THREADS=1
R=${1:-out/tables}
ITERATIONS=${2:-2000}
DATA=src/dexgrasp_dataset/data
mkdir -p "$R/eval"

train() {  # name, train_sampler arguments...
  local name=$1; shift
  [ -f "$R/$name/final_ema.pt" ] && return
  scripts/ros2run dexgrasp_sampler train_sampler --data-root $DATA --iterations "$ITERATIONS" \
    --batch-size 64 --threads 1 --checkpoint-every 500 --out "$R/$name" --resume "$@" > "$R/$name.log" 2>&1
}
evaluate() {  # name, row label, evaluate_sampler arguments...
  local name=$1 label=$2; shift 2
  [ -f "$R/eval/$name/results.json" ] && return
  scripts/ros2run dexgrasp_sampler evaluate_sampler "$@" --n 32 --bootstrap 500 --out "$R/eval/$name" \
    --name "$label" > "$R/eval_$name.log" 2>&1
}

train fullset --ablation fullset
evaluate fullset "fullset (T=100)" --checkpoint "$R/fullset/final_ema.pt"
for hand in ezgripper barrett robotiq_3finger allegro shadowhand; do
  train "baseline_$hand" --ablation baseline --hands $hand
done
evaluate baseline "baseline (5 per-hand models)" \
  --checkpoint "$R"/baseline_{ezgripper,barrett,robotiq_3finger,allegro,shadowhand}/final_ema.pt
for ablation in handclass pc pc+handclass; do
  train $ablation --ablation $ablation
  evaluate $ablation $ablation --checkpoint "$R/$ablation/final_ema.pt"
done
for T in 500 1000; do
  train "fullset_t$T" --ablation fullset --diffusion-steps $T
  evaluate "fullset_t$T" "T=$T, DDIM-10" --checkpoint "$R/fullset_t$T/final_ema.pt"
done
for pair in fullset:100 fullset_t500:500 fullset_t1000:1000; do      # ancestral DDPM: all T steps
  name=${pair%%:*} T=${pair##*:}
  evaluate "${name}_ddpm" "T=$T, DDPM ($T steps)" --checkpoint "$R/$name/final_ema.pt" --sampler ddpm
done

E=$R/eval
scripts/ros2run dexgrasp_sampler evaluation_table $E/baseline/results.json $E/handclass/results.json \
  $E/pc/results.json $E/pc+handclass/results.json $E/fullset/results.json --out docs/results/table1
scripts/ros2run dexgrasp_sampler evaluation_table "T=100, DDIM-10=$E/fullset/results.json" \
  $E/fullset_ddpm/results.json $E/fullset_t500/results.json $E/fullset_t500_ddpm/results.json \
  $E/fullset_t1000/results.json $E/fullset_t1000_ddpm/results.json --out docs/results/table2
