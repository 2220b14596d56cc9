# CI-sized policy-versus-data budget study.
name: tiny-policy-share
seed: 0
steps: 150
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: e^-2, bits_per_slot: 15000}
  schedule: {kind: share, policy_share: 0.5}
task: {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true}
learner:
  kind: 3dpg
  critic: {hidden: [32, 16]}
  batch_size: 16
  learning_starts: 32
  replay_capacity: 1000
train: {eval_every: 3, eval_episodes: 1}
sweep:
  seeds: [0]
  grid:
    network.schedule.policy_share: [0.25, 0.75]
