#!/bin/bash
# rel-yaw DP pilot: 3 seeds on Table I's "w/ aug" dataset, 10,000 steps, evaluated at action
# horizon 1 like docs/records/dp-ah1 (100 episodes a trigger; held-out seed 7 and Table I's seed 0)
cd /work/runs/s31
V=./vfaug-ry
D=repro/datasets/w-aug/dataset.mcap
train() { [ -s ry-s$1/policy.json ] || $V train --dataset $D --policy dp --steps 10000 --seed $1 --rel-yaw --out ry-s$1 --quiet --json > train-ry-s$1.log 2>&1; }
ev() { # seed, eval seed
  [ -s ry-$2-s$1.json ] || $V eval --model ry-s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ry-$2-s$1.json 2> ry-$2-s$1.err; }
while [ ! -s ry-s0/policy.json ]; do sleep 15; done
train 1 & train 2 &
[ -d trace-ry-s0 ] || $V eval --model ry-s0 --perturb-steps --triggers pre-grasp --episodes 100 --seed 0 --trace trace-ry-s0 --json --quiet > trace-ry-s0.json 2> trace-ry-s0.err
ev 0 0; ev 0 7
wait
for s in 1 2; do ev $s 0; ev $s 7; done
echo done > pilot.done
