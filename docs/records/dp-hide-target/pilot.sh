#!/bin/bash
# 15,000-step DP at lr 1e-3 (seed 0 collapses at grasp/closing there: 36/100, 38/100) with the
# network blind to gripper_target (the commanded finger opening, i.e. the last action's grip):
# is the collapse the policy copying its own gripper command? 3 seeds, Table I's episodes.
cd /work/runs/s33/hide
while [ ! -f /work/runs/s33/speed/speed.done ]; do sleep 10; done
V=/work/runs/s33/bin4/vfaug
D=/work/runs/s32/repro/datasets/w-aug/dataset.mcap
train() { [ -s s$1/policy.json ] || $V train --dataset $D --policy dp --steps 15000 --hide-gripper-target --seed $1 --out s$1 --quiet --json > train-s$1.json 2> train-s$1.err; }
ev() { [ -s ev-$2-s$1.json ] || $V eval --model s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ev-$2-s$1.json 2> ev-$2-s$1.err; }
train 0 & train 1 & train 2 &
wait
for s in 0 1 2; do ev $s 0; done
echo done > pilot.done
