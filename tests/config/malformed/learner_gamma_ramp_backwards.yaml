# expect: learner.gamma_ramp
name: malformed
seed: 0
steps: 5
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: ideal}
task: {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 5}
train: {eval_every: 0, eval_episodes: 1}
learner:
  kind: 3dpg
  actor: {hidden: [8]}
  critic: {hidden: [8]}
  batch_size: 4
  learning_starts: 8
  replay_capacity: 100
  gamma: 0.7
  gamma_final: 0.9
  gamma_ramp: [200, 100]
