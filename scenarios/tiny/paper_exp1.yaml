# CI-sized Experiment 1: tiny networks, 8 epochs of 25 steps, 2 seeds.
name: tiny-exp1
seed: 0
steps: 200
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: ideal}
task:
  {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true,
   observation: [landmarks, others]}
learner:
  kind: 3dpg
  critic: {hidden: [32, 16]}
  batch_size: 16
  learning_starts: 32
  replay_capacity: 1000
train: {eval_every: 4, eval_episodes: 1, checkpoint_every: 4}
sweep:
  seeds: [0, 1]
  configs:
    - {label: 3dpg, set: {learner.kind: 3dpg}}
    - {label: maddpg, set: {learner.kind: maddpg}}
