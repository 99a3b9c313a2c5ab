#!/bin/bash
# Seed 0's 20k-step DP again, with the EMA snapshots at 10k/12.5k/15k/17.5k: where does its
# grasp/closing collapse appear? Evaluated on Table I's episodes (eval seed 0).
cd /work/runs/s33/snap
V=/work/runs/s33/bin/vfaug
D=/work/runs/s32/repro/datasets/w-aug/dataset.mcap
[ -s s0/policy.json ] || $V train --dataset $D --policy dp --steps 20000 --seed 0 --snapshot-at 10000,12500,15000,17500 --out s0 --quiet --json > train-s0.json 2> train-s0.err
ev() { [ -s ev-$2.json ] || $V eval --model $1 --perturb-steps --triggers grasp,closing --episodes 100 --seed 0 --json --quiet > ev-$2.json 2> ev-$2.err; }
for k in 10000 12500 15000 17500; do ev s0/snapshots/$k $k; done
echo done > pilot.done
