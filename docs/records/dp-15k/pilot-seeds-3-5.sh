#!/bin/bash
# 15,000-step DP at lr 1e-3, training seeds 3, 4, 5: how often does a seed collapse at grasp and
# closing as seed 0 does (seeds 1 and 2 did not)? Table I's "w/ aug" dataset, Table I's episodes.
cd /work/runs/s33/k15b
while [ ! -f /work/runs/s33/speed/speed.done ]; do sleep 10; done
V=/work/runs/s33/bin4/vfaug
D=/work/runs/s32/repro/datasets/w-aug/dataset.mcap
train() { [ -s s$1/policy.json ] || $V train --dataset $D --policy dp --steps 15000 --seed $1 --out s$1 --quiet --json > train-s$1.json 2> train-s$1.err; }
ev() { [ -s ev-$2-s$1.json ] || $V eval --model s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ev-$2-s$1.json 2> ev-$2-s$1.err; }
train 3 & train 4 & train 5 &
wait
for s in 3 4 5; do ev $s 0; done
echo done > pilot.done
