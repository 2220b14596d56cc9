# The built-in default scenario (`cosim run` with no file): a short version of the
# paper's Experiment 2 — 3DPG on the coordination task over Bernoulli channels at
# lambda = e^-2 (15000 bits per slot, one policy version then 33 tuples), 300 epochs.
# About a minute on two cores; the reward climbs from ~0.15 to ~0.27.
name: default-3dpg-e2
seed: 0
steps: 7500
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: e^-2, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 33}
task: {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true}
learner: {kind: 3dpg}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 50}
