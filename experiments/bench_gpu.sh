#!/usr/bin/env bash
# The simulator and loop benchmarks of docs/benchmarks.md on one GPU, in one call:
#
#   experiments/bench_gpu.sh DIR [STEP...]
#
# Steps (default: all, in this order): eval (the clean OVG-Nav loop at
# batches 1024 and 4096 against the landed every-box, ungated loop in the same
# run), noisy (the loop with depth odometry at batch 1024, its stage share),
# odometry (depth odometry's batched rate and drift), sim (the simulator's
# workloads, ray casting against the card's FP32 peak), and, where MJX's Warp
# implementation imports (the warp extra), warp (the two ray casters on the
# same frames), eval-warp (the loop on each) and sim-warp. Not in the
# default list: world (ovgjax bench world, the mp3d-like preset's structure
# and its six bound agents on 200 validation episodes, small cameras, into
# DIR/world/; WORLD_FLAGS are added to its flags, e.g. "--preset tiny
# --episodes 4 --max-steps 30" for a dry run; its limit is WORLD_S, default
# 420 s: 181 s on an H200 for 200 episodes of the 21-room world). Each
# writes DIR/NAME.json and DIR/NAME.log and prints its table; a step that
# overruns its seconds (STEP_S, default 270) is stopped and the next one
# runs, keeping what the stopped one wrote. `ovgjax` is `python3 -m ovgjax.cli`.
set -uo pipefail
dir=${1:?usage: bench_gpu.sh DIR [STEP...]}
shift
steps=${*:-eval noisy odometry sim warp eval-warp sim-warp}
mkdir -p "$dir"
warp=$(python3 -c "from ovgjax.sim.warp_render import available; print(int(available()))")

bench() {  # name, bench arguments...
  local name=$1
  shift
  timeout "${STEP_S:-270}" python3 -m ovgjax.cli bench "$@" --out "$dir/$name.json" > "$dir/$name.log" 2>&1
  echo "$name rc $?"
  grep -v -e '^Module ' -e 'it/s\]$' "$dir/$name.log" | tail -24
}

for step in $steps; do
  case $step in
    eval) bench eval eval --batches 1024,4096 --steps 32 --repeats 3 --budget-s 15 ;;
    noisy) bench eval-noisy eval --batches 1024 --steps 16 --repeats 3 --budget-s 10 --reference off --odometry depth ;;
    odometry) bench odometry odometry --rate-batch 4096 --episodes 16 --steps 120 ;;
    sim) bench sim sim --batches 256,1024,4096 --steps 8 --repeats 3 --budget-s 10 --reference-solver none ;;
    world)
      timeout "${WORLD_S:-420}" python3 -m ovgjax.cli bench world --small-cameras --batch 500 --workers 14 \
        ${WORLD_FLAGS:-} --out "$dir/world" > "$dir/world.log" 2>&1
      echo "world rc $?"
      tail -24 "$dir/world.log" ;;
    warp | eval-warp | sim-warp)
      if [[ $warp != 1 ]]; then echo "$step skipped: MJX's Warp implementation is not installed"; continue; fi
      case $step in
        warp) bench warp warp --batches 256,1024,4096 --repeats 3 --budget-s 8 ;;
        eval-warp) bench eval-warp eval --renderers warp,jax --batches 1024,4096 --steps 32 --repeats 3 --budget-s 12 --reference off ;;
        sim-warp) bench sim-warp sim --batches 1024,4096 --steps 8 --repeats 3 --budget-s 8 --modes step+front,step+front+pano \
          --warp on --reference-solver none --reference-contacts off --reference-render off ;;
      esac ;;
    *) echo "unknown step $step (eval, noisy, odometry, sim, warp, eval-warp, sim-warp, world)"; exit 2 ;;
  esac
done
