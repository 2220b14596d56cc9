# Learning a state-dependent split over multi-hop flooding, part D = 8 (part D = 4, with
# the commands of both: multihop_split_d4.yaml).
# The multihop study's D = 8 part (multihop_d8.yaml: task, network with 8 slots per step,
# learner with Lillicrap et al.'s OU never reset) on its 2 x 4 grid at e^-1, with a
# shorter-sighted critic (gamma 0.7, not 0.9) and 4 times the epochs (4000 of 25 steps).
#   cosim sweep scenarios/multihop_split_d8.yaml --out runs/multihop_split_d8 --workers 2
name: multihop-split
seed: 0
steps: 100000
network:
  topology: {kind: grid, n_agents: 8, rows: 2, cols: 4}
  channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 42}
  slots_per_step: 8
task:
  kind: spread
  n_agents: 8
  n_landmarks: 8
  horizon: 25
  coordination: false
  observation: [landmarks, others]
  landmark_positions: [-0.75, -0.5, -0.25, -0.5, 0.25, -0.5, 0.75, -0.5,
                       -0.75, 0.5, -0.25, 0.5, 0.25, 0.5, 0.75, 0.5]
learner:
  kind: 3dpg
  critic: {hidden: [256, 64]}
  gamma: 0.7
  batch_size: 64
  learning_starts: 256
  tau: 0.05
  optimizer: {schedule: constant, actor_lr: 0.001, critic_lr: 0.001}
  exploration: {kind: ou, theta: 0.15, sigma: 0.2, dt: 1.0, reset: never}
train: {eval_every: 200, eval_episodes: 5, checkpoint_every: 200}
sweep:
  seeds: [0, 1, 2]
  configs:
    # a 2 x 4 grid, flooding at e^-1: up to 4 hops
    - {label: "d8,grid,flooding,lambda=e^-1,gamma=0.7", set: {learner.gamma: 0.7}}
