# expect: learner.policy
name: malformed
seed: 0
steps: 5
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: ideal}
task: {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 5, observation: [position]}
train: {eval_every: 0, eval_episodes: 1}
learner: {kind: scripted, policy: nearest_landmark}
