#!/bin/bash
# MLP w/ aug, 3 seeds, 10,000 steps (Table I's), on the same episodes as the DP
cd /work/runs/s30
for s in 0 1 2; do [ -s mlp-s$s/policy.json ] || ./vfaug-old train --dataset waug/dataset.mcap --policy mlp --steps 10000 --seed $s --out mlp-s$s --quiet --json > train-mlp-s$s.log 2>&1; done
for s in 0 1 2; do for e in 7 0; do [ -s mlp-$e-s$s.json ] || ./vfaug-old eval --model mlp-s$s --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $e --json --quiet > mlp-$e-s$s.json; done; done
echo done > mlp.done
