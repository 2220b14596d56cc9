# Networked learning beyond two agents: 3DPG over multi-hop networks with flooding.
# Task: the spread task's coverage reward with 4 agents and 4 fixed landmarks (stations at
# (+-0.5, +-0.5), the same every epoch; agents redrawn every epoch), so the agents must
# split the stations among themselves; observation [landmarks, others] (14 numbers).
# Why fixed landmarks, and the baselines: docs/results/multihop/README.md.
# Learner: 3DPG with the fast configuration (critic 256-64, batch 64, Polyak 0.05,
# constant step size 1e-3), 800 epochs of 25 steps (20,000 steps; about 2.5 minutes a run).
# Network: equal airtime, one policy version (4 fragments of 15,000 bits) then 56 tuples
# (4 slots of 14); flooding forwards everything it hears.
#   cosim sweep scenarios/multihop_study.yaml --out runs/multihop --workers 2
#   cosim report runs/multihop --out docs/results/multihop --eval-episodes 500 --workers 2
# Labels: "D, topology, routing, lambda" of the run; "kind=..." names a learner other than 3DPG.
name: multihop-study
seed: 0
steps: 20000
network:
  topology: {kind: full, n_agents: 4}
  channel: {kind: ideal}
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
  batch_size: 64
  learning_starts: 256
  tau: 0.05
  optimizer: {schedule: constant, actor_lr: 0.001, critic_lr: 0.001}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 100}
sweep:
  seeds: [0, 1, 2]
  configs:
    # the ideal channel: every agent has every tuple and policy at once (one hop)
    - {label: "d4,centralized", set: {learner.kind: 3dpg}}
    - {label: "d4,centralized,kind=maddpg", set: {learner.kind: maddpg}}
    - {label: "d4,kind=random", set: {learner: {kind: random}}}
    # a line 0-1-2-3: up to 3 hops
    - label: "d4,line,flooding,lambda=e^-1"
      set:
        network.topology: {kind: line, n_agents: 4}
        network.channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
    - label: "d4,line,flooding,lambda=e^-2"
      set:
        network.topology: {kind: line, n_agents: 4}
        network.channel: {kind: bernoulli, p: e^-2, bits_per_slot: 15000}
    # no forwarding: an agent hears its neighbours only
    - label: "d4,line,single-hop,lambda=e^-1"
      set:
        network.topology: {kind: line, n_agents: 4}
        network.channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
        network.routing: {kind: none}
    # a 2 x 2 grid (a ring of 4): up to 2 hops
    - label: "d4,grid,flooding,lambda=e^-1"
      set:
        network.topology: {kind: grid, n_agents: 4, rows: 2, cols: 2}
        network.channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
    - label: "d4,grid,flooding,lambda=e^-2"
      set:
        network.topology: {kind: grid, n_agents: 4, rows: 2, cols: 2}
        network.channel: {kind: bernoulli, p: e^-2, bits_per_slot: 15000}
