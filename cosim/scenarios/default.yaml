# The built-in default scenario (`cosim run` with no file): a short version of the
# paper's Experiment 2 — 3DPG on the coordination task over Bernoulli channels at
# lambda = e^-2 (15000 bits per slot, one policy version then 75 tuples: equal airtime),
# agents observing the landmarks and each other (the paper's text), 300 epochs.
# A few minutes on two cores.
name: default-3dpg-e2
seed: 0
steps: 7500
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: e^-2, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 75}
task:
  {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true,
   observation: [landmarks, others]}
learner: {kind: 3dpg}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 50}
