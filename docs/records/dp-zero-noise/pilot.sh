#!/bin/bash
# Table I's three "w/ aug" DPs (stop 32's reproduce run), sampled from x_T = 0 instead of a noise
# draw (sidecar zero_noise = true in copies), Table I's episodes (eval seed 0), then, after the
# speed measurements, the held-out ones (eval seed 7).
cd /work/runs/s33/zn
while [ ! -f /work/runs/s33/k15/pilot.done ]; do sleep 10; done
V=/work/runs/s33/bin2/vfaug
ev() { [ -s ev-$2-s$1.json ] || $V eval --model s$1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed $2 --json --quiet > ev-$2-s$1.json 2> ev-$2-s$1.err; }
for s in 0 1 2; do ev $s 0; done
echo done0 > pilot.done0
/work/runs/s33/speed.sh > /work/runs/s33/speed/log.txt 2>&1
for s in 0 1 2; do ev $s 7; done
echo done > pilot.done
