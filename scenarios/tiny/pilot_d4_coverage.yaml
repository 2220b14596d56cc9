# CI-sized version of the 4-agent pilot: 6 epochs of 25 steps, small networks.
name: tiny-pilot-d4
seed: 0
steps: 150
network:
  topology: {kind: full, n_agents: 4}
  channel: {kind: ideal}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 75}
task:
  {kind: spread, n_agents: 4, n_landmarks: 4, horizon: 25, coordination: false,
   observation: [landmarks, others]}
learner:
  kind: 3dpg
  critic: {hidden: [32, 16]}
  batch_size: 16
  learning_starts: 32
  replay_capacity: 1000
train: {eval_every: 2, eval_episodes: 1, checkpoint_every: 2}
