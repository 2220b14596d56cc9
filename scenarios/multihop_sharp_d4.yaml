# A reward that is not flat, part D = 4 (part D = 8: multihop_sharp_d8.yaml). Both are
# reported in the last section of docs/results/multihop_split/README.md. This is the split
# study's D = 4 part (multihop_split_d4.yaml: gamma 0.7, 4000 epochs, the grid over flooding
# at e^-1) with one change: the coverage factor exp(-d / 0.25) instead of exp(-d / 1). At
# scale 1 random actions already score 0.60-0.70 of a maximum of 1, and at D = 8 an agent
# 0.03 short of its station costs the team 0.4 %. At 0.25 random scores 0.14-0.24, and the
# same miss costs 1.5 %.
#   cosim sweep scenarios/multihop_sharp_d4.yaml --out runs/multihop_sharp_d4 --workers 2
#   cosim sweep scenarios/multihop_sharp_d8.yaml --out runs/multihop_sharp_d8 --workers 2
#   cosim diagnose runs/multihop_sharp_d4 --episodes 100
#   cosim diagnose runs/multihop_sharp_d8 --episodes 100
name: multihop-sharp
seed: 0
steps: 100000
network:
  topology: {kind: grid, n_agents: 4, rows: 2, cols: 2}
  channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 56}
task:
  kind: spread
  n_agents: 4
  n_landmarks: 4
  horizon: 25
  coordination: false
  coverage_scale: 0.25
  observation: [landmarks, others]
  landmark_positions: [-0.5, -0.5, 0.5, -0.5, -0.5, 0.5, 0.5, 0.5]
learner:
  kind: 3dpg
  critic: {hidden: [256, 64]}
  gamma: 0.7
  batch_size: 64
  learning_starts: 256
  tau: 0.05
  optimizer: {schedule: constant, actor_lr: 0.001, critic_lr: 0.001}
train: {eval_every: 200, eval_episodes: 5, checkpoint_every: 200}
sweep:
  seeds: [0, 1, 2]
  configs:
    # a 2 x 2 grid (a ring of 4), flooding at e^-1: up to 2 hops
    - {label: "d4,grid,flooding,lambda=e^-1,gamma=0.7,scale=0.25", set: {learner.gamma: 0.7}}
