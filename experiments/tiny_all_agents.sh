#!/usr/bin/env bash
# Every agent, clean and noisy, on the tiny preset's unseen validation houses
# (the README's CPU table): the demo's data and model, the two Table III
# ablations trained the same way, then `ovgjax eval` of all six agents.
#
#   experiments/tiny_all_agents.sh DIR
#
# Writes DIR/eval/all/{report.json,report.md}; about 45 min on 2 CPU cores.
set -euo pipefail
dir=${1:?usage: tiny_all_agents.sh DIR}
ovgjax() { python3 -m ovgjax.cli "$@"; }
ovgjax demo --out "$dir"
brief=(--data "$dir/ovgs/tiny" --steps 200 --chunk 100 --batch 32 --layers 2 --width 64 --lr 3e-4 --beta 10)
ovgjax train "${brief[@]}" --out "$dir/train/commonsense-only" --no-visual
ovgjax train "${brief[@]}" --out "$dir/train/visual-only" --no-commonsense
ovgjax eval --preset tiny --agents ovgnav,random,commonsense-only,visual-only,frontier,oracle \
  --model "$dir/train/tiny" --model-commonsense-only "$dir/train/commonsense-only" \
  --model-visual-only "$dir/train/visual-only" --settings clean,noisy --small-cameras --batch 16 \
  --max-nodes 64 --max-steps 300 --out "$dir/eval/all"
