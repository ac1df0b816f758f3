#!/usr/bin/env bash
# The mp3d-like pipeline on one GPU: OVGs along shortest paths in the 56
# training houses, OVGNet at the paper's 10 x 512 (and the two ablations of
# Table III), then every agent on the 11 unseen validation houses, clean and
# noisy. Each stage is one `ovgjax` command; stages run in the order given.
#
#   experiments/paper_scale.sh DIR [generate] [train] [ablations] [eval-clean] [eval-noisy]
#
# (`ablations` is the stages `commonsense-only` and `visual-only`, which can
# also be run alone, e.g. as concurrent processes on one card.)
#
# Sizes come from the environment (defaults in brackets): GEN_S [300] seconds
# of collection, GEN_EPISODES [all] at most this many episodes per split,
# GEN_BATCH [512] episodes per rollout, EPOCHS [8] passes over
# the collected snapshots (at least MIN_STEPS [500] steps of batch 512),
# EVAL_EPISODES [44] validation episodes (spread over the houses),
# EVAL_BATCH [220] environments per evaluation rollout, MAX_STEPS [500].
# Logs and reports stay under DIR; `ovgjax` is `python3 -m ovgjax.cli`.
set -uo pipefail
dir=${1:?usage: paper_scale.sh DIR STAGE...}
shift
stages=${*:-generate train ablations eval-clean eval-noisy}
stages=${stages//ablations/commonsense-only visual-only}
mkdir -p "$dir"
ovgjax() { python3 -m ovgjax.cli "$@"; }

schedule() {  # "--steps S --chunk C": EPOCHS passes over the training snapshots
  python3 - "$dir/ovgs/train/manifest.json" <<'EOF'
import json, math, os, sys
n = json.load(open(sys.argv[1]))["snapshots"]
epochs, floor = float(os.environ.get("EPOCHS", 8)), int(os.environ.get("MIN_STEPS", 500))
steps = max(floor, math.ceil(epochs * n / 512))
chunk = min(250, steps)
print(f"--steps {-(-steps // chunk) * chunk} --chunk {chunk}")
EOF
}

train_one() {  # name, extra flags
  local name=$1
  shift
  ovgjax train --data "$dir/ovgs" --out "$dir/train/$name" $(schedule) --batch 512 "$@" \
    > "$dir/train-$name.log" 2>&1
  echo "train $name rc $?: $(tail -1 "$dir/train-$name.log")"
}

evaluate() {  # setting
  ovgjax eval --preset mp3d-like --agents ovgnav,random,oracle,commonsense-only,visual-only,frontier \
    --model "$dir/train/ovgnet" --model-commonsense-only "$dir/train/commonsense-only" \
    --model-visual-only "$dir/train/visual-only" --settings "$1" --max-episodes "${EVAL_EPISODES:-44}" \
    --batch "${EVAL_BATCH:-220}" --max-steps "${MAX_STEPS:-500}" --out "$dir/eval-$1" > "$dir/eval-$1.log" 2>&1
  echo "eval $1 rc $?"
  sed -n '/^mp3d-like/,$p' "$dir/eval-$1.log"
}

for stage in $stages; do
  t0=$(date +%s)
  case $stage in
    generate)
      ovgjax generate ovgs --preset mp3d-like --batch "${GEN_BATCH:-512}" --time-budget "${GEN_S:-300}" \
        ${GEN_EPISODES:+--max-episodes "$GEN_EPISODES"} --out "$dir/ovgs" > "$dir/generate.log" 2>&1
      echo "generate rc $?"
      grep -E "^(train|val):|^houses" "$dir/generate.log" ;;
    train) train_one ovgnet ;;
    commonsense-only) train_one commonsense-only --no-visual ;;
    visual-only) train_one visual-only --no-commonsense ;;
    eval-clean) evaluate clean ;;
    eval-noisy) evaluate noisy ;;
    *) echo "unknown stage $stage"; exit 2 ;;
  esac
  echo "== $stage: $(( $(date +%s) - t0 )) s"
done
