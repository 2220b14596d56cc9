# Learning a state-dependent split over multi-hop flooding, part D = 4 (part D = 8:
# multihop_split_d8.yaml; the two are reported together in docs/results/multihop_split/).
# The multihop study's (multihop_d4.yaml) task, network and learner with two changes:
# a shorter-sighted critic (gamma 0.7, not 0.9) and 5 times the epochs (4000 of 25 steps).
# Why: at gamma 0.9 every run settles on one fixed split of the stations (agent i to
# station s(i), whatever the start), and a fixed split can at best tie the `own_landmark`
# baseline, which is the best fixed split flown perfectly; at gamma 0.7 the agents learn
# who covers which from where they start (docs/results/multihop_split/README.md).
#   cosim sweep scenarios/multihop_split_d4.yaml --out runs/multihop_split_d4 --workers 2
#   cosim sweep scenarios/multihop_split_d8.yaml --out runs/multihop_split_d8 --workers 2
#   cosim report runs/multihop_split_d4 runs/multihop_split_d8 \
#       --out docs/results/multihop_split --eval-episodes 500 --workers 2
name: multihop-split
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
    - {label: "d4,grid,flooding,lambda=e^-1,gamma=0.7", set: {learner.gamma: 0.7}}
