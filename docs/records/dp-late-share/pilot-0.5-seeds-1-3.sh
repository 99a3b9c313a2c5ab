#!/bin/bash
# object_late_share 0.5, 15k at lr 1e-3, the three seeds that did not collapse on the default data (1, 2, 3).
cd /work/runs/s33/late5
V=/work/runs/s33/bin5/vfaug
D=/work/runs/s33/late5/data/dataset.mcap
train() { [ -s s$1/policy.json ] || $V train --dataset $D --policy dp --steps 15000 --seed $1 --out s$1 --quiet --json > train-s$1.json 2> train-s$1.err; }
ev() { [ -s ev-$2-s$1.json ] || $V eval --model s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ev-$2-s$1.json 2> ev-$2-s$1.err; }
train 1 & train 2 & train 3 &
wait
for s in 1 2 3; do ev $s 0; done
echo done > pilot-123.done
