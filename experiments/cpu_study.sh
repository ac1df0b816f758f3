#!/usr/bin/env bash
# The value-signal study on a CPU: what the features carry and what OVGNet
# learns from them, on the mp3d-like houses with small cameras.
#
#   experiments/cpu_study.sh DIR [STAGE...]
#
# Stages (default: all, in this order):
#   generate  OVGs from the oracle and from the agent exploring with random
#             subgoals, half the episodes each, for GEN_S [1800] seconds
#             (GEN_STEPS [300] steps of exploration an episode)
#   prior     ovgjax bench prior: the commonsense prior's room types beside the houses'
#   signal    ovgjax bench signal: each cue alone ranking the 12 directions,
#             PAIRS [40] pairs in each of 11 training and 11 validation houses,
#             the scene encoder beside the earlier area-mean one
#   train     OVGNet (LAYERS [3] x WIDTH [128]) trained on DIR/ovgs in these
#             forms, each into DIR/train/NAME: paper (flattened placeholders,
#             x / y, the L2 + adjacency loss, the last of STEPS [1500] steps of BATCH [32]),
#             transfer (the shared slot encoder, both kinds of position, the
#             ranking term, the model of the chunk that ranks DEV [8] held-out
#             training houses best, early stopping after PATIENCE [4] chunks),
#             and transfer's ablations without psi (visual-only), without phi
#             (commonsense-only) and without either (geometry-only)
#   model     ovgjax bench signal with the transfer model's cue
#   table     the offline Table II analogue of the trainings (experiments/study_table.py)
#
# Everything is written under DIR (logs beside each result); `ovgjax` is
# `python3 -m ovgjax.cli` (run it from the repository's virtual environment).
set -uo pipefail
dir=${1:?usage: cpu_study.sh DIR [STAGE...]}
shift
stages=${*:-generate prior signal train model table}
mkdir -p "$dir/train"
ovgjax() { python3 -m ovgjax.cli "$@"; }
net=(--layers "${LAYERS:-3}" --width "${WIDTH:-128}" --head-width 64 --out-hidden 128 --batch "${BATCH:-32}"
  --steps "${STEPS:-1500}" --chunk "${CHUNK:-150}" --lr "${LR:-3e-4}" --weight-decay "${WD:-1e-3}")
transfer=(--slot-width 64 --positions both --rank-weight "${RANK:-1}" --dropout 0.2 --dev-houses "${DEV:-8}"
  --early-stop "${PATIENCE:-4}")

train_one() {  # name, flags...
  local name=$1
  shift
  ovgjax train --data "$dir/ovgs" --out "$dir/train/$name" --fresh "${net[@]}" "$@" > "$dir/train/$name.log" 2>&1
  echo "train $name rc $?"
  grep -E "^(kept|finished|early|paused|non-finite)|^  (oracle|random) snapshots" "$dir/train/$name.log"
}

for stage in $stages; do
  t0=$(date +%s)
  case $stage in
    generate)
      ovgjax generate ovgs --preset mp3d-like --small-cameras --policy oracle:0.5,random:0.5 --batch 32 \
        --max-steps "${GEN_STEPS:-300}" --time-budget "${GEN_S:-1800}" --out "$dir/ovgs" > "$dir/generate.log" 2>&1
      echo "generate rc $?"
      grep -E "^(train|val):" "$dir/generate.log" ;;
    prior) ovgjax bench prior --out "$dir/prior.json" 2>/dev/null | tail -1 ;;
    signal) ovgjax bench signal --pairs "${PAIRS:-40}" --out "$dir/signal.json" 2>/dev/null ;;
    train)
      train_one paper
      train_one transfer "${transfer[@]}"
      train_one visual-only "${transfer[@]}" --no-commonsense
      train_one commonsense-only "${transfer[@]}" --no-visual
      train_one geometry-only "${transfer[@]}" --no-visual --no-commonsense ;;
    model)
      ovgjax bench signal --pairs "${PAIRS:-40}" --encoders scene --model "$dir/train/transfer" \
        --out "$dir/signal-model.json" 2>/dev/null ;;
    table) python3 "$(dirname "$0")/study_table.py" "$dir" ;;
    *) echo "unknown stage $stage"; exit 2 ;;
  esac
  echo "== $stage: $(( $(date +%s) - t0 )) s"
done
