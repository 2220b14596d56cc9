# CI-sized Experiment 2: Bernoulli channels at two lambdas beside the centralized run.
name: tiny-exp2
seed: 0
steps: 200
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
  schedule: {kind: alternate, tuples_per_batch: 75}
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
  seeds: [0]
  configs:
    - {label: centralized, set: {network.channel: {kind: ideal}}}
    - {label: lambda=e^-1, set: {network.channel.p: e^-1}}
    - {label: lambda=e^-4, set: {network.channel.p: e^-4}}
