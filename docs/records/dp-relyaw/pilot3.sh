#!/bin/bash
cd /work/runs/s31
V=./ry/vfaug
for s in 0 1 2; do [ -s ry-7-s$s.json ] || $V eval --model ry-s$s --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed 7 --json --quiet > ry-7-s$s.json 2> ry-7-s$s.err; done
echo done > pilot3.done
