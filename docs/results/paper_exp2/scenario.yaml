# The paper's Experiment 2: 3DPG over independent Bernoulli channels (15000 bits per
# slot), lambda in {e^-1, e^-2, e^-3, e^-4}, beside the centralized run; 10 seeds, 1500
# epochs of 25 steps. The task is Experiment 1's (the paper's text: landmarks and the other
# agent observed, 8 numbers, so 25 tuples fit a slot and a policy takes 3 slots); the
# schedule gives policies and tuples equal airtime, one policy version (3 slots) then 75
# tuples (3 slots), the paper's "equal weight" (see docs/results/README.md).
#   cosim sweep scenarios/paper_exp2.yaml --out runs/paper_exp2 --workers 2
name: paper-exp2
seed: 0
steps: 37500
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: e^-4, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 75}
task:
  {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true,
   observation: [landmarks, others]}
learner: {kind: 3dpg}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 100}
sweep:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  configs:
    - {label: centralized, set: {network.channel: {kind: ideal}}}
    - {label: lambda=e^-1, set: {network.channel.p: e^-1}}
    - {label: lambda=e^-2, set: {network.channel.p: e^-2}}
    - {label: lambda=e^-3, set: {network.channel.p: e^-3}}
    - {label: lambda=e^-4, set: {network.channel.p: e^-4}}
