#!/bin/bash
. /work/main/.venv/bin/activate
T=${1:-open_scissors}
for seed in 0 1; do for pace in timed feedback; do for sg in 0 0.3 0.5; do
  f=$T-$pace-d$sg-s$seed.hdf5
  n=$(dexteach demos synth --task $T --count 6 --seed $seed --pacing $pace --execution-noise $sg --out $f --force 2>&1 | grep -c "success True")
  echo "== $T pace=$pace sigma=$sg seed=$seed demos_success=$n/6"
  dexteach bc $f --epochs 10 100 1000 --filter none --episodes 16 --seed $seed --cfg bc.std=residual 2>&1 | grep -E "^\| (clone|demos)"
done; done; done
