# CI-sized version of the multi-hop study's D = 4 part: 4 epochs of 25 steps, small
# networks, three of its configs (ideal channel, line with flooding, line without
# forwarding), one seed.
name: tiny-multihop-d4
seed: 0
steps: 100
network:
  topology: {kind: full, n_agents: 4}
  channel: {kind: ideal}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 56}
task:
  kind: spread
  n_agents: 4
  n_landmarks: 4
  horizon: 25
  coordination: false
  observation: [landmarks, others]
  landmark_positions: [-0.5, -0.5, 0.5, -0.5, -0.5, 0.5, 0.5, 0.5]
learner:
  kind: 3dpg
  critic: {hidden: [32, 16]}
  batch_size: 16
  learning_starts: 32
  replay_capacity: 1000
  tau: 0.05
  optimizer: {schedule: constant, actor_lr: 0.001, critic_lr: 0.001}
train: {eval_every: 2, eval_episodes: 1, checkpoint_every: 2}
sweep:
  seeds: [0]
  configs:
    - {label: "d4,centralized", set: {learner.kind: 3dpg}}
    - label: "d4,line,flooding,lambda=e^-1"
      set:
        network.topology: {kind: line, n_agents: 4}
        network.channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
    - label: "d4,line,single-hop,lambda=e^-1"
      set:
        network.topology: {kind: line, n_agents: 4}
        network.channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
        network.routing: {kind: none}
