#!/bin/bash
# DDIM inference steps pilot: the same "w/ aug" DP weights of Table I (seeds 0-2), their sidecar's
# inference_steps set to N (8, 16 = default, 32), horizon 1, Table I's episodes (eval seed 0,
# 100 episodes a trigger), the three event triggers.
cd /work/runs/s32/ddim
V=/work/runs/s32/bin/vfaug
M=/work/runs/s32/repro/models
for n in 16 32 8; do
  for s in 0 1 2; do
    d=dp-s$s-n$n
    if [ ! -s $d/policy.json ]; then
      mkdir -p $d && cp $M/w-aug-dp-s$s/model.safetensors $d/ &&
      python3 -c "
import json;j=json.load(open('$M/w-aug-dp-s$s/policy.json'));j['dp']['inference_steps']=$n;json.dump(j,open('$d/policy.json','w'),indent=1)"
    fi
    [ -s ev-$d.json ] || $V eval --model $d --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed 0 --json --quiet > ev-$d.json 2> ev-$d.err
  done
done
echo done > pilot.done
