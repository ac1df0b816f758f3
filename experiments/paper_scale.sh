#!/usr/bin/env bash
# The mp3d-like pipeline on one GPU: OVGs in the 56 training houses from a mix
# of the shortest-path oracle and the agents' own exploration, OVGNet at the
# paper's 10 x 512 (and the two ablations of Table III) for several seeds,
# then every agent on the 11 unseen validation houses. Each stage is one
# `ovgjax` command; stages run in the order given.
#
#   experiments/paper_scale.sh DIR STAGE...
#
# Stages: generate (round 1: GEN_POLICY), train (the method, every seed),
# commonsense-only, visual-only (the ablations, every seed; `ablations` is
# both), dagger (round 2: collect with OVG-Nav and the seed-0 model, appended
# to the store, then train and ablations run again on the grown set into
# DIR/train2), eval-clean, eval-noisy (every agent of EVAL_AGENTS, the
# models of every seed pooled).
#
# Sizes come from the environment (defaults in brackets): GEN_POLICY
# [oracle:0.75,random:0.25] the policies' shares of the episodes,
# GEN_EPISODES [all] at most this many episodes per split (GEN_VAL_EPISODES
# [GEN_EPISODES] for the validation split), GEN_S [none]
# seconds of collection, GEN_BATCH [512] episodes per rollout, GEN_STEPS
# [500] the exploring policies' step budget, DAGGER_EPISODES [512], EPOCHS
# [6] passes over the training snapshots, SEEDS [0 1 2], EVAL_EPISODES [440]
# validation episodes (spread over the houses), EVAL_BATCH [1100]
# environments per evaluation rollout, EVAL_NAME [the setting] the report's
# folder DIR/eval-NAME, EVAL_AGENTS
# [ovgnav,random,oracle,commonsense-only,visual-only,frontier], MAX_STEPS
# [500]; PRESET [mp3d-like], and GEN_FLAGS, TRAIN_FLAGS, EVAL_FLAGS [none]
# extra flags of each command (a CPU dry run: PRESET=tiny with small sizes).
# Logs and reports stay under DIR; `ovgjax` is `python3 -m ovgjax.cli`.
set -uo pipefail
dir=${1:?usage: paper_scale.sh DIR STAGE...}
shift
stages=${*:-generate train ablations eval-clean}
stages=${stages//ablations/commonsense-only visual-only}
seeds=${SEEDS:-0 1 2}
preset=${PRESET:-mp3d-like}
mkdir -p "$dir"
ovgjax() { python3 -m ovgjax.cli "$@"; }

train_one() {  # runs-folder, name, extra flags: one model per seed, the seeds one after another
  local runs=$1 name=$2
  shift 2
  for s in $seeds; do
    ovgjax train --data "$dir/ovgs" --out "$runs/$name-s$s" --epochs "${EPOCHS:-6}" --chunk "${CHUNK:-150}" --batch 512 \
      --seed "$s" ${TRAIN_FLAGS:-} "$@" > "$runs/$name-s$s.log" 2>&1
    echo "train $name seed $s rc $?: $(grep -E '^(finished|paused|non-finite)' "$runs/$name-s$s.log" | tail -1)"
    grep -E '^  (oracle|random|ovgnav) snapshots' "$runs/$name-s$s.log"
  done
}

train_all() {  # runs-folder: the method and both ablations as concurrent processes on the card
  mkdir -p "$1"
  train_one "$1" ovgnet &
  train_one "$1" commonsense-only --no-visual &
  train_one "$1" visual-only --no-commonsense &
  wait
}

models() {  # runs-folder, name: the seeds' folders, comma-separated
  local out=""
  for s in $seeds; do out+="${out:+,}$1/$2-s$s"; done
  echo "$out"
}

evaluate() {  # setting
  local runs=$dir/train
  [[ -d $dir/train2 ]] && runs=$dir/train2
  ovgjax eval --preset "$preset" ${EVAL_FLAGS:-} --agents "${EVAL_AGENTS:-ovgnav,random,oracle,commonsense-only,visual-only,frontier}" \
    --model "$(models "$runs" ovgnet)" --model-commonsense-only "$(models "$runs" commonsense-only)" \
    --model-visual-only "$(models "$runs" visual-only)" --settings "$1" --max-episodes "${EVAL_EPISODES:-440}" \
    --batch "${EVAL_BATCH:-1100}" --max-steps "${MAX_STEPS:-500}" --out "$dir/eval-${EVAL_NAME:-$1}" \
    > "$dir/eval-${EVAL_NAME:-$1}.log" 2>&1
  echo "eval $1 rc $?"
  sed -n "/^$preset/,\$p" "$dir/eval-${EVAL_NAME:-$1}.log"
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
    commonsense-only) mkdir -p "$dir/train"; train_one "$dir/train" commonsense-only --no-visual ;;
    visual-only) mkdir -p "$dir/train"; train_one "$dir/train" visual-only --no-commonsense ;;
    train-all) train_all "$dir/train" ;;
    dagger)
      generate ovgnav:1 "${DAGGER_EPISODES:-512}" --append --model "$dir/train/ovgnet-s${seeds%% *}" --seed 1
      train_all "$dir/train2" ;;
    eval-clean) evaluate clean ;;
    eval-noisy) evaluate noisy ;;
    *) echo "unknown stage $stage"; exit 2 ;;
  esac
  echo "== $stage: $(( $(date +%s) - t0 )) s"
done
