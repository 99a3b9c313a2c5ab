#!/bin/bash
cd /work/runs/s31
V=./ry/vfaug
ev() { [ -s ry-$2-s$1.json ] || $V eval --model ry-s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ry-$2-s$1.json 2> ry-$2-s$1.err; }
for s in 0 1 2; do ev $s 0; done
for s in 0 1 2; do ev $s 7; done
echo done > pilot.done
