#!/usr/bin/env bash
# The mp3d-like pipeline on one GPU: OVGs in the 56 training houses from a mix
# of the shortest-path oracle and the agents' own exploration, OVGNet at the
# paper's 10 x 512 (and the two ablations of Table III) for several seeds,
# then every agent on the 11 unseen validation houses. Each stage is one
# `ovgjax` command; stages run in the order given.
#
#   experiments/paper_scale.sh DIR STAGE...
#
# Stages: generate (round 1: GEN_POLICY), train (the method), train-all (the
# method and both ablations of Table III as concurrent processes), reference
# (the method with --reference-model, the reference code's larger OVGNet, in
# reference-ovgnet), train-options (train-all and reference at once), dagger
# (round 2: collect with OVG-Nav and the first seed's model, appended to the
# store, then train-all again on the grown set into DIR/train2), eval-clean,
# eval-noisy (every agent of EVAL_AGENTS, the models of every seed pooled;
# where reference-ovgnet exists it runs as the agent "reference" on the same
# episodes, so the two model options compare on online NRS). Each name is one
# folder DIR/train/NAME of seed-S models, every seed trained in one vmapped
# program (`ovgjax train --seeds`).
#
# Sizes come from the environment (defaults in brackets): GEN_POLICY
# [oracle:0.75,random:0.25] the policies' shares of the episodes,
# GEN_EPISODES [all] at most this many episodes per split (GEN_VAL_EPISODES
# [GEN_EPISODES] for the validation split), GEN_S [none]
# seconds of collection, GEN_BATCH [512] episodes per rollout, GEN_STEPS
# [500] the exploring policies' step budget, DAGGER_EPISODES [512], TRAIN_RECIPE
# [the transfer options below; "--epochs 6" for the paper's form] with STEPS
# [1500] at most, TRAIN_BATCH [256] snapshots a step (at 512, each of train-all's three 3-seed trainings
# needs one 21.7 GiB allocation, more than its share of an 80 GB card), CHUNK [50] steps a chunk, DEV_HOUSES [6] training houses held
# out for the model's selection, PATIENCE [4] chunks, SEEDS [0 1 2], EVAL_EPISODES [440]
# validation episodes (spread over the houses), EVAL_BATCH [1100]
# environments per evaluation rollout, EVAL_NAME [the setting] the report's
# folder DIR/eval-NAME, EVAL_AGENTS
# [ovgnav,random,committed-random,farthest,nearest,oracle,room-oracle,prior-oracle,room-path-oracle,
# commonsense-only,visual-only,frontier], MAX_STEPS [500], TRAIN_MEM_FRACTION [0.3] each concurrent
# training's share of the card's memory; PRESET [mp3d-like], and GEN_FLAGS, TRAIN_FLAGS, EVAL_FLAGS [none]
# extra flags of each command (a CPU dry run: PRESET=tiny with small sizes).
# Logs and reports stay under DIR; `ovgjax` is `python3 -m ovgjax.cli`.
set -uo pipefail
dir=${1:?usage: paper_scale.sh DIR STAGE...}
shift
stages=${*:-generate train-all eval-clean}
seeds=${SEEDS:-0 1 2}
preset=${PRESET:-mp3d-like}
mkdir -p "$dir"
ovgjax() { python3 -m ovgjax.cli "$@"; }
# The training options that transfer (docs/results.md, the CPU study): a shared slot encoder, both
# kinds of position, the ranking term, and the model of the chunk that ranks held-out training
# houses best, with early stopping. TRAIN_RECIPE="--epochs 6" trains the paper's form instead.
TRANSFER="--steps ${STEPS:-1500} --lr 3e-4 --weight-decay 1e-3 --slot-width 64 --positions both --rank-weight 1
  --dropout 0.2 --dev-houses ${DEV_HOUSES:-6} --early-stop ${PATIENCE:-4}"

train_one() {  # runs-folder, name, extra flags: one model per seed, all seeds in one vmapped program
  local runs=$1 name=$2
  shift 2
  ovgjax train --data "$dir/ovgs" --out "$runs/$name" --chunk "${CHUNK:-50}" --batch "${TRAIN_BATCH:-256}" \
    --seeds "${seeds// /,}" ${TRAIN_RECIPE-$TRANSFER} ${TRAIN_FLAGS:-} "$@" > "$runs/$name.log" 2>&1
  echo "train $name (seeds $seeds) rc $?:"
  grep -E '^(finished|paused|non-finite)|^  (oracle|random|ovgnav) snapshots' "$runs/$name.log"
}

train_all() {  # runs-folder: the method and both ablations as concurrent processes
  mkdir -p "$1"
  # Three processes share one card: each takes at most this share of its memory (JAX's default is 0.75).
  export XLA_PYTHON_CLIENT_MEM_FRACTION=${TRAIN_MEM_FRACTION:-0.3}
  train_one "$1" ovgnet &
  train_one "$1" commonsense-only --no-visual &
  train_one "$1" visual-only --no-commonsense &
  wait
}

runs_folder() { if [[ -d $dir/train2 ]]; then echo "$dir/train2"; else echo "$dir/train"; fi; }

evaluate() {  # setting, report name
  local runs variant=()
  runs=$(runs_folder)
  # The reference code's OVGNet, where trained, runs as one more OVG-Nav agent on the same episodes.
  [[ -d $runs/reference-ovgnet && ${EVAL_AGENTS:-ovgnav} == *ovgnav* ]] && variant=(--variant "reference=$runs/reference-ovgnet")
  ovgjax eval --preset "$preset" ${EVAL_FLAGS:-} \
    --agents "${EVAL_AGENTS:-ovgnav,random,committed-random,farthest,nearest,oracle,room-oracle,prior-oracle,room-path-oracle,commonsense-only,visual-only,frontier}" \
    --model "$runs/ovgnet" --model-commonsense-only "$runs/commonsense-only" --model-visual-only "$runs/visual-only" \
    "${variant[@]}" --settings "$1" --max-episodes "${EVAL_EPISODES:-440}" --batch "${EVAL_BATCH:-1100}" \
    --max-steps "${MAX_STEPS:-500}" --out "$dir/eval-$2" > "$dir/eval-$2.log" 2>&1
  echo "eval $2 rc $?"
  sed -n "/^$preset/,\$p" "$dir/eval-$2.log"
}

generate() {  # policy mix, episodes, extra flags
  ovgjax generate ovgs --preset "$preset" ${GEN_FLAGS:-} --policy "$1" --batch "${GEN_BATCH:-512}" --max-steps "${GEN_STEPS:-500}" \
    ${2:+--max-episodes "$2"} ${GEN_VAL_EPISODES:+--max-val-episodes "$GEN_VAL_EPISODES"} ${GEN_S:+--time-budget "$GEN_S"} --out "$dir/ovgs" "${@:3}" >> "$dir/generate.log" 2>&1
  echo "generate $1 rc $?"
  grep -E "^(train|val):|^houses" "$dir/generate.log" | tail -3
}

for stage in $stages; do
  t0=$(date +%s)
  case $stage in
    generate) generate "${GEN_POLICY:-oracle:0.75,random:0.25}" "${GEN_EPISODES:-}" ;;
    train) mkdir -p "$dir/train"; train_one "$dir/train" ovgnet ;;
    reference) mkdir -p "$dir/train"; train_one "$dir/train" reference-ovgnet --reference-model ;;
    train-options) train_all "$dir/train" & (mkdir -p "$dir/train"; train_one "$dir/train" reference-ovgnet --reference-model) & wait ;;
    train-all) train_all "$dir/train" ;;
    dagger)
      generate ovgnav:1 "${DAGGER_EPISODES:-512}" --append --model "$dir/train/ovgnet/seed-${seeds%% *}" --seed 1
      train_all "$dir/train2" ;;
    eval-clean) evaluate clean "${EVAL_NAME:-clean}" ;;
    eval-noisy) evaluate noisy "${EVAL_NAME:-noisy}" ;;
    *) echo "unknown stage $stage"; exit 2 ;;
  esac
  echo "== $stage: $(( $(date +%s) - t0 )) s"
done
