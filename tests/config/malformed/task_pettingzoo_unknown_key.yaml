# expect: task.n_agents
name: malformed
seed: 0
steps: 5
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: ideal}
task: {kind: pettingzoo, env: mpe2.simple_spread_v4, kwargs: {N: 2, continuous_actions: true}, horizon: 5, n_agents: 2}
train: {eval_every: 0, eval_episodes: 1}
learner:
  kind: 3dpg
  actor: {hidden: [8]}
  critic: {hidden: [8]}
  batch_size: 4
  learning_starts: 8
  replay_capacity: 100
