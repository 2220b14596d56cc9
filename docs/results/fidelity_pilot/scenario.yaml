# Fidelity pilot: each open reading of the paper against today's default, 3 seeds, full
# length (1500 epochs of 25 steps). Experiment 1's task (centralized, ideal channel) for
# the exploration and observation readings, 3DPG first and MADDPG's default early (so
# that a pilot cut short still has what the claims need); Experiment 2's lambda = e^-4 for
# the tuple schedule (3DPG only). Report: docs/results/fidelity_pilot/.
#   cosim sweep scenarios/fidelity_pilot.yaml --out runs/fidelity_pilot --workers 2
#   cosim report runs/fidelity_pilot --out docs/results/fidelity_pilot --eval-episodes 500
# Labels are "reading,kind=learner".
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
  configs:
    # today's default: OU restarted every epoch (std grows to 0.125 in an epoch),
    # landmarks-only observation (6 numbers, the authors' 986-parameter actor)
    - {label: "default,kind=3dpg", set: {learner.kind: 3dpg}}
    # the authors' noise class: the OU process is never reset (stationary std 0.56)
    - label: "ou-never,kind=3dpg"
      set: {learner.kind: 3dpg, learner.exploration.reset: never}
    # the paper's text: relative positions of the landmarks and the other agent (8 numbers)
    - label: "obs-others,kind=3dpg"
      set: {learner.kind: 3dpg, task.observation: [landmarks, others]}
    # MADDPG on today's default, early: the 3DPG-vs-MADDPG claims need it
    - {label: "default,kind=maddpg", set: {learner.kind: maddpg}}
    # ... plus the agent's own heading as (cos, sin) (10 numbers)
    - label: "obs-others-heading,kind=3dpg"
      set: {learner.kind: 3dpg, task.observation: [landmarks, others, heading]}
    # Experiment 2 at lambda = e^-4 with equal airtime: one policy (3 slots), then 3 slots
    # of tuples; today's 33-tuple schedule is e4-tuples33 below
    - label: e4-tuples99
      set:
        learner.kind: 3dpg
        network.channel: {kind: bernoulli, p: e^-4, bits_per_slot: 15000}
        network.schedule: {kind: alternate, tuples_per_batch: 99}
    - label: "ou-never,kind=maddpg"
      set: {learner.kind: maddpg, learner.exploration.reset: never}
    - label: "obs-others,kind=maddpg"
      set: {learner.kind: maddpg, task.observation: [landmarks, others]}
    # Experiment 2 at lambda = e^-4, today's schedule: one policy, then one slot of 33 tuples
    - label: e4-tuples33
      set:
        learner.kind: 3dpg
        network.channel: {kind: bernoulli, p: e^-4, bits_per_slot: 15000}
        network.schedule: {kind: alternate, tuples_per_batch: 33}
    # Lillicrap et al.'s OU settings, never reset (stationary std 0.37, time constant 7)
    - label: "ou-lillicrap,kind=3dpg"
      set:
        learner.kind: 3dpg
        learner.exploration: {kind: ou, theta: 0.15, sigma: 0.2, dt: 1.0, reset: never}
