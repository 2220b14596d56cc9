# What-if (the paper's future work): what share of a fixed channel should carry policies
# rather than tuples? 3DPG over Bernoulli e^-3 and e^-4 with the `share` schedule, sweeping
# the fraction of a node's access slots given to policy fragments, beside the paper's
# `alternate` schedule (one policy version, then 75 tuples: equal airtime, the reading of
# Experiment 2). Task and layout are Experiment 2's (docs/results/README.md).
# 36 full-length runs, about 2.7 hours on 2 cores; it can run in parts, one seed each,
# kept with `cosim pack` and reported together:
#   cosim sweep scenarios/whatif_policy_share.yaml --out runs/policy_share_s0 --workers 2 \
#       --set 'sweep.seeds=[0]'
#   cosim pack runs/policy_share_s0 results/policy_share_s0 --eval-episodes 500 --workers 2
#   cosim report results/policy_share_s0 results/policy_share_s1 results/policy_share_s2 \
#       --out docs/results/policy_share
name: whatif-policy-share
seed: 0
steps: 37500
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: e^-3, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: share, policy_share: 0.5}
task:
  {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true,
   observation: [landmarks, others]}
learner: {kind: 3dpg}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 100}
sweep:
  seeds: [0, 1, 2]
  grid:
    network.channel.p: [e^-3, e^-4]
    network.schedule.policy_share: [0.1, 0.25, 0.5, 0.75, 0.9]
  configs:
    - {label: share}
    - label: alternate,lambda=e^-3
      with_grid: false
      set: {network.schedule: {kind: alternate, tuples_per_batch: 75}, network.channel.p: e^-3}
    - label: alternate,lambda=e^-4
      with_grid: false
      set: {network.schedule: {kind: alternate, tuples_per_batch: 75}, network.channel.p: e^-4}
