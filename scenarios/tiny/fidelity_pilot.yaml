# CI-sized fidelity pilot: each reading for a few epochs with tiny networks, 1 seed, plus
# the scripted baselines as learner kinds.
name: tiny-fidelity
seed: 0
steps: 100
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: ideal}
task: {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true}
learner:
  kind: 3dpg
  critic: {hidden: [32, 16]}
  batch_size: 16
  learning_starts: 32
  replay_capacity: 1000
train: {eval_every: 2, eval_episodes: 1}
sweep:
  seeds: [0]
  configs:
    - {label: default}
    - {label: ou-never, set: {learner.exploration.reset: never}}
    - {label: obs-others, set: {task.observation: [landmarks, others]}}
    - {label: obs-others-heading, set: {task.observation: [landmarks, others, heading]}}
    - {label: preact-reg, set: {learner.actor_preact_reg: 0.001}}
    - label: e4-tuples99
      set:
        network.channel: {kind: bernoulli, p: e^-4, bits_per_slot: 15000}
        network.schedule: {kind: alternate, tuples_per_batch: 99}
    - {label: stand-still, set: {learner: {kind: scripted, policy: constant, action: [0.001, 0.0]}}}
    - {label: nearest-landmark, set: {learner: {kind: scripted, policy: nearest_landmark}}}
