#!/bin/bash
# 20,000-step DP at a peak learning rate of 5e-4 (the default is 1e-3): does training seed 0's
# grasp/closing collapse (it appears between 10k and 12.5k at 1e-3) go? 3 seeds, Table I's
# "w/ aug" dataset, Table I's episodes (eval seed 0), then held-out ones (eval seed 7).
cd /work/runs/s33/lr
V=/work/runs/s33/bin/vfaug
D=/work/runs/s32/repro/datasets/w-aug/dataset.mcap
train() { [ -s s$1/policy.json ] || $V train --dataset $D --policy dp --steps 20000 --lr 5e-4 --seed $1 --snapshot-at 10000,12500,15000 --out s$1 --quiet --json > train-s$1.json 2> train-s$1.err; }
ev() { [ -s ev-$2-s$1.json ] || $V eval --model s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ev-$2-s$1.json 2> ev-$2-s$1.err; }
train 0 & train 1 & train 2 &
wait
for s in 0 1 2; do ev $s 0; done
echo done0 > pilot.done0
for s in 0 1 2; do ev $s 7; done
echo done > pilot.done
