# The paper's Experiment 1: 3DPG vs MADDPG with centralized training (no AoI: the ideal
# channel delivers every policy and tuple in the step it was sent) on the coordination
# variant of the spread task, 2 agents, 3 landmarks, 10 seeds, 1500 epochs of 25 steps.
# Each agent observes the landmarks and the other agent relative to itself (the paper's
# text; see docs/results/README.md, "The open readings", for why this is the default).
#   cosim sweep scenarios/paper_exp1.yaml --out runs/paper_exp1 --workers 2
name: paper-exp1
seed: 0
steps: 37500
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: ideal}
task:
  {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true,
   observation: [landmarks, others]}
learner: {kind: 3dpg}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 100}
sweep:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  configs:
    - {label: 3dpg, set: {learner.kind: 3dpg}}
    - {label: maddpg, set: {learner.kind: maddpg}}
