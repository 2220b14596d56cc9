# Networked learning beyond two agents, part D = 8: 3DPG over multi-hop networks with
# flooding (part D = 4: multihop_d4.yaml, which has the commands of both).
# Task: the spread task's coverage reward with 8 agents and 8 fixed landmarks (stations on
# a 2 x 4 lattice, x in {-0.75, -0.25, 0.25, 0.75}, y in {-0.5, 0.5}); observation
# [landmarks, others] (30 numbers). docs/results/multihop/README.md says why.
# Learner: part D = 4's, with Lillicrap et al.'s OU exploration never reset (theta 0.15,
# sigma 0.2, dt 1: with the paper's epoch-restarted process 8 agents settle with two pairs
# on one station each), 1000 epochs of 25 steps (25,000 steps).
# Network: equal airtime, one policy version (6 fragments of 15,000 bits) then 42 tuples
# (6 slots of 7), and 8 slots per step: with the paper's one slot per step no agent of 8
# ever holds a complete global tuple on the line or the grid, even at e^-1 (every agent
# needs 7 others' tuples a step, and each crosses up to 7 hops), so 3DPG never trains;
# 8 slots give the line and grid at e^-1 about the data the 4-agent part has at one slot.
#   cosim sweep scenarios/multihop_d8.yaml --out runs/multihop_d8 --workers 2
name: multihop-study
seed: 0
steps: 25000
network:
  topology: {kind: full, n_agents: 8}
  channel: {kind: ideal}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 42}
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
  batch_size: 64
  learning_starts: 256
  tau: 0.05
  optimizer: {schedule: constant, actor_lr: 0.001, critic_lr: 0.001}
  exploration: {kind: ou, theta: 0.15, sigma: 0.2, dt: 1.0, reset: never}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 100}
sweep:
  seeds: [0, 1, 2]
  configs:
    - {label: "d8,centralized", set: {learner.kind: 3dpg}}
    - {label: "d8,centralized,kind=maddpg", set: {learner.kind: maddpg}}
    - {label: "d8,kind=random", set: {learner: {kind: random}}}
    # a line 0-1-...-7: up to 7 hops
    - label: "d8,line,flooding,lambda=e^-1"
      set:
        network.topology: {kind: line, n_agents: 8}
        network.channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
        network.slots_per_step: 8
    - label: "d8,line,flooding,lambda=e^-2"
      set:
        network.topology: {kind: line, n_agents: 8}
        network.channel: {kind: bernoulli, p: e^-2, bits_per_slot: 15000}
        network.slots_per_step: 8
    - label: "d8,line,single-hop,lambda=e^-1"
      set:
        network.topology: {kind: line, n_agents: 8}
        network.channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
        network.slots_per_step: 8
        network.routing: {kind: none}
    # a 2 x 4 grid: up to 4 hops
    - label: "d8,grid,flooding,lambda=e^-1"
      set:
        network.topology: {kind: grid, n_agents: 8, rows: 2, cols: 4}
        network.channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
        network.slots_per_step: 8
    - label: "d8,grid,flooding,lambda=e^-2"
      set:
        network.topology: {kind: grid, n_agents: 8, rows: 2, cols: 4}
        network.channel: {kind: bernoulli, p: e^-2, bits_per_slot: 15000}
        network.slots_per_step: 8
