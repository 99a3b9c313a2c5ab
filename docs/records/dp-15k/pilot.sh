#!/bin/bash
# 15,000-step DP at the default peak learning rate (1e-3): the schedule anneals before 20k's seed-0
# collapse point (12.5k of a 20k run). 3 seeds, Table I's "w/ aug" dataset, Table I's episodes.
cd /work/runs/s33/k15
V=/work/runs/s33/bin/vfaug
D=/work/runs/s32/repro/datasets/w-aug/dataset.mcap
train() { [ -s s$1/policy.json ] || $V train --dataset $D --policy dp --steps 15000 --seed $1 --out s$1 --quiet --json > train-s$1.json 2> train-s$1.err; }
ev() { [ -s ev-$2-s$1.json ] || $V eval --model s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ev-$2-s$1.json 2> ev-$2-s$1.err; }
train 0 & train 1 & train 2 &
wait
for s in 0 1 2; do ev $s 0; done
echo done > pilot.done
