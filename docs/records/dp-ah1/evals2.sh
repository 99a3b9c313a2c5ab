#!/bin/bash
# DP w/ aug at action horizon 1 vs 4 on Table I's evaluation episodes (seed 0), 100 a trigger
cd /work/runs/s30
run() { [ -s t1-$1.json ] || ./vfaug-old eval --model $2 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed 0 --json --quiet > t1-$1.json 2> t1-$1.err; }
run s0-ah1 dp-s0-ah1
run s1-ah1 dp-s1-ah1
run s0-ah4 dp-s0
run s1-ah4 dp-s1
while ! grep -q final_loss train-s2.log; do sleep 20; done
d=dp-s2-ah1; mkdir -p $d; cp dp-s2/model.safetensors $d/; jq ".dp.action_horizon=1" dp-s2/policy.json > $d/policy.json
run s2-ah1 dp-s2-ah1
run s2-ah4 dp-s2
# held-out seed 7 for seed 2
[ -s eval-s2-ah4.json ] || ./vfaug-old eval --model dp-s2 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed 7 --json --quiet > eval-s2-ah4.json
[ -s eval-s2-ah1.json ] || ./vfaug-old eval --model dp-s2-ah1 --perturb-steps --triggers pre-grasp,grasp,closing --episodes 100 --seed 7 --json --quiet > eval-s2-ah1.json
echo done > evals2.done
