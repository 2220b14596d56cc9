# CI-sized fidelity pilot: the old default, the chosen observation and the e^-4 schedule
# for a few epochs with tiny networks, 1 seed, and a scripted baseline as a learner kind.
name: tiny-fidelity
seed: 0
steps: 75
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
    - {label: obs-others, set: {task.observation: [landmarks, others]}}
    - label: e4-tuples99
      set:
        network.channel: {kind: bernoulli, p: e^-4, bits_per_slot: 15000}
        network.schedule: {kind: alternate, tuples_per_batch: 99}
    - {label: stand-still, set: {learner: {kind: scripted, policy: constant, action: [0.001, 0.0]}}}
