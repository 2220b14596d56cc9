# Fidelity pilot: each open reading of the paper against today's default, 3DPG and MADDPG,
# 3 seeds, full length (1500 epochs of 25 steps). Experiment 1's task (centralized, ideal
# channel) for the exploration and observation readings; Experiment 2's lambda = e^-4 for
# the tuple schedule (3DPG only). See docs/results/fidelity_pilot/ for the report.
#   cosim sweep scenarios/fidelity_pilot.yaml --out runs/fidelity_pilot --workers 2
#   cosim report runs/fidelity_pilot --out docs/results/fidelity_pilot
name: fidelity-pilot
seed: 0
steps: 37500
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: ideal}
task: {kind: spread, n_agents: 2, n_landmarks: 3, horizon: 25, coordination: true}
learner: {kind: 3dpg}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 100}
sweep:
  seeds: [0, 1, 2]
  grid:
    learner.kind: [3dpg, maddpg]
  configs:
    # today's default: OU restarted every epoch, landmarks-only observation (6 numbers)
    - {label: default}
    # the authors' noise class: the OU process is never reset (stationary std 0.56)
    - {label: ou-never, set: {learner.exploration.reset: never}}
    # Lillicrap et al.'s OU settings, never reset (stationary std 0.37, time constant 7)
    - label: ou-lillicrap
      set: {learner.exploration: {kind: ou, theta: 0.15, sigma: 0.2, dt: 1.0, reset: never}}
    # the paper's text: relative positions of the landmarks and the other agent (8 numbers)
    - {label: obs-others, set: {task.observation: [landmarks, others]}}
    # ... plus the agent's own heading as (cos, sin) (10 numbers)
    - {label: obs-others-heading, set: {task.observation: [landmarks, others, heading]}}
    # Experiment 2 at lambda = e^-4: today's schedule (one policy, then one slot of 33 tuples)
    - label: e4-tuples33
      with_grid: false
      set:
        network.channel: {kind: bernoulli, p: e^-4, bits_per_slot: 15000}
        network.schedule: {kind: alternate, tuples_per_batch: 33}
    # ... equal airtime: one policy (3 slots), then 3 slots of tuples
    - label: e4-tuples99
      with_grid: false
      set:
        network.channel: {kind: bernoulli, p: e^-4, bits_per_slot: 15000}
        network.schedule: {kind: alternate, tuples_per_batch: 99}
