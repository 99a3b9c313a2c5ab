#!/bin/bash
# 20,000-step DP pilot at horizon 1: 3 seeds on Table I's "w/ aug" dataset (the defaults otherwise),
# evaluated like docs/records/dp-ddim (Table I's episodes, eval seed 0) and on held-out ones (eval seed 7; run
# by hand after the sampling study, with the same command).
cd /work/runs/s32/dp20k
V=/work/runs/s32/bin/vfaug
D=/work/runs/s32/repro/datasets/w-aug/dataset.mcap
train() { [ -s s$1/policy.json ] || $V train --dataset $D --policy dp --steps 20000 --seed $1 --out s$1 --quiet --json > train-s$1.json 2> train-s$1.err; }
ev() { [ -s ev-$2-s$1.json ] || $V eval --model s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ev-$2-s$1.json 2> ev-$2-s$1.err; }
train 0 & train 1 & train 2 &
wait
for s in 0 1 2; do ev $s 0; done
for s in 0 1 2; do ev $s 7; done
echo done > pilot.done
