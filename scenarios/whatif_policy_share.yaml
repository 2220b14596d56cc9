# What-if (the paper's future work): what share of the channel should carry policies
# rather than tuples? 3DPG over Bernoulli e^-3 with the `share` schedule, sweeping the
# fraction of access slots given to policy fragments.
#   cosim sweep scenarios/whatif_policy_share.yaml --out runs/policy_share --workers 2
name: whatif-policy-share
seed: 0
steps: 37500
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: e^-3, bits_per_slot: 15000}
  schedule: {kind: share, policy_share: 0.5}
task: {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true}
learner: {kind: 3dpg}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 100}
sweep:
  seeds: [0, 1, 2]
  grid:
    network.schedule.policy_share: [0.1, 0.25, 0.5, 0.75, 0.9]
