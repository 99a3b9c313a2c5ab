#!/bin/bash
# The data hypothesis for the DP's grasp collapse past 10k steps: the main job's dataset with 50 %
# of the field's re-placements drawn from the 8 steps up to the lift (the closing gripper;
# late.toml: field.object_late_share = 0.5; 48,101 transitions against 49,553). 15,000 steps at
# lr 1e-3 for the three seeds that collapsed on the default dataset (0, 4, 5), Table I's episodes.
cd /work/runs/s33/late5
V=/work/runs/s33/bin5/vfaug
D=/work/runs/s33/late5/data/dataset.mcap
train() { [ -s s$1/policy.json ] || $V train --dataset $D --policy dp --steps 15000 --seed $1 --out s$1 --quiet --json > train-s$1.json 2> train-s$1.err; }
ev() { [ -s ev-$2-s$1.json ] || $V eval --model s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ev-$2-s$1.json 2> ev-$2-s$1.err; }
train 0 & train 4 & train 5 &
wait
for s in 0 4 5; do ev $s 0; done
echo done > pilot.done
