# CI-sized version of multihop_entity_d4.yaml: 4 epochs of 25 steps, a small critic,
# the 2 x 2 grid with flooding at e^-1, the entity actor and half the slots for data.
name: tiny-multihop-entity-d4
seed: 0
steps: 100
network:
  topology: {kind: grid, n_agents: 4, rows: 2, cols: 2}
  channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: share, policy_share: 0.5}
task:
  kind: spread
  n_agents: 4
  n_landmarks: 4
  horizon: 25
  coordination: false
  coverage_scale: 0.25
  observation: [landmarks, others]
  landmark_positions: [-0.5, -0.5, 0.5, -0.5, -0.5, 0.5, 0.5, 0.5]
learner:
  kind: 3dpg
  actor: {kind: entity, sets: [0, 4, 8, 3], width: 8, layers: 1, heads: 2, out_init: 0.01}
  critic: {hidden: [32, 16]}
  gamma: 0.7
  batch_size: 16
  learning_starts: 32
  replay_capacity: 1000
train: {eval_every: 2, eval_episodes: 1, checkpoint_every: 2}
sweep:
  seeds: [0]
  configs:
    - {label: "d4,grid,flooding,lambda=e^-1,entity,share=0.5,scale=0.25", set: {}}
    # the ideal channel: every agent has every tuple and policy at once (one hop)
    - {label: "d4,centralized,entity,scale=0.25", set: {network.topology: {kind: full, n_agents: 4}, network.channel: {kind: ideal}}}
