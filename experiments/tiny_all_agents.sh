#!/usr/bin/env bash
# Every agent, clean and noisy, on the tiny preset's unseen validation houses
# (the README's CPU table): the demo's data and model, the two Table III
# ablations trained with the demo model's own settings, then `ovgjax eval` of
# all six agents with the demo evaluation's settings.
#
#   experiments/tiny_all_agents.sh DIR
#
# Writes DIR/eval/all/{report.md,eval.json}; about 45 min on 2 CPU cores.
set -euo pipefail
dir=${1:?usage: tiny_all_agents.sh DIR}
ovgjax() { python3 -m ovgjax.cli "$@"; }
flags() {  # FILE KEY...: the recorded "args" of a run as command-line flags
  python3 - "$@" <<'PY'
import json, sys
args = json.load(open(sys.argv[1]))["args"]
out = []
for key in sys.argv[2:]:
    value, flag = args[key], "--" + key.replace("_", "-")
    out += [flag] if value is True else [] if value is False else [flag, str(value)]
print(" ".join(out))
PY
}
ovgjax demo --out "$dir"
brief=$(flags "$dir/train/tiny/summary.json" data steps chunk batch lr weight_decay alpha beta layers width seed)
ovgjax train $brief --out "$dir/train/commonsense-only" --no-visual
ovgjax train $brief --out "$dir/train/visual-only" --no-commonsense
same=$(flags "$dir/eval/tiny/eval.json" preset max_steps batch max_nodes small_cameras front_candidates_only seed)
ovgjax eval $same --agents ovgnav,random,commonsense-only,visual-only,frontier,oracle \
  --model "$dir/train/tiny" --model-commonsense-only "$dir/train/commonsense-only" \
  --model-visual-only "$dir/train/visual-only" --settings clean,noisy --out "$dir/eval/all"
