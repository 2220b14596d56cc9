# The multi-hop study's best learner, part D = 8 (part D = 4: multihop_entity_d4.yaml),
# reported in docs/results/multihop_split/README.md ("A sharper reward gets the speed").
# It is multihop_sharp_d8.yaml (the 2 x 4 grid over flooding at e^-1, coverage factor
# exp(-d / 0.25), gamma 0.7) with the two changes of the D = 4 part: an entity actor over
# the local state's 8 landmarks (from column 0) and 7 other agents (from column 16), and
# half of every step's slots for data (schedule share 0.5). About 6-7 hours a run on 2
# cores (AMD EPYC); runs checkpoint every 200 epochs and `cosim sweep` resumes them.
# The sweep runs it over flooding at e^-1 (the runs the study's bar is read on) and, as
# the reference, over the ideal channel (every tuple and policy at every agent at once).
#   cosim sweep scenarios/multihop_entity_d8.yaml --out runs/multihop_entity_d8 --workers 2
#   cosim report runs/multihop_entity_d8 --eval-episodes 500
#   cosim diagnose runs/multihop_entity_d8 --episodes 100
name: multihop-sharp
seed: 0
steps: 100000
network:
  topology: {kind: grid, n_agents: 8, rows: 2, cols: 4}
  channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: share, policy_share: 0.5}
  slots_per_step: 8
task:
  kind: spread
  n_agents: 8
  n_landmarks: 8
  horizon: 25
  coordination: false
  coverage_scale: 0.25
  observation: [landmarks, others]
  landmark_positions: [-0.75, -0.5, -0.25, -0.5, 0.25, -0.5, 0.75, -0.5,
                       -0.75, 0.5, -0.25, 0.5, 0.25, 0.5, 0.75, 0.5]
learner:
  kind: 3dpg
  actor: {kind: entity, sets: [0, 8, 16, 7], width: 16, layers: 2, heads: 4, out_init: 0.01}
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
    - {label: "d8,grid,flooding,lambda=e^-1,entity,share=0.5,scale=0.25", set: {}}
    # the ideal channel: every agent has every tuple and policy at once (one hop)
    - {label: "d8,centralized,entity,scale=0.25", set: {network.topology: {kind: full, n_agents: 8}, network.channel: {kind: ideal}}}
