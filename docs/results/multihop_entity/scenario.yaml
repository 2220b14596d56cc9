# The multi-hop study's best learner, part D = 4 (part D = 8: multihop_entity_d8.yaml),
# reported in docs/results/multihop_split/README.md ("A sharper reward gets the speed").
# It is multihop_sharp_d4.yaml (the 2 x 2 grid over flooding at e^-1, coverage factor
# exp(-d / 0.25), gamma 0.7) with two changes:
# - an entity actor: attention over the local state's two sets of 2-D points (4 landmarks
#   from column 0, then 3 other agents from column 8), so that the actor sees the same
#   function whichever landmark or agent sits in which slot;
# - half of every step's slots for data (schedule share 0.5) instead of alternating
#   policy and data steps, so tuples age less.
# The sweep runs it over flooding at e^-1 (the runs the study's bar is read on) and, as
# the reference, over the ideal channel (every tuple and policy at every agent at once).
#   cosim sweep scenarios/multihop_entity_d4.yaml --out runs/multihop_entity_d4 --workers 2
#   cosim report runs/multihop_entity_d4 --eval-episodes 500
#   cosim diagnose runs/multihop_entity_d4 --episodes 100
name: multihop-sharp
seed: 0
steps: 100000
network:
  topology: {kind: grid, n_agents: 4, rows: 2, cols: 2}
  channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: share, policy_share: 0.5}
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
  actor: {kind: entity, sets: [0, 4, 8, 3], width: 16, layers: 2, heads: 4, out_init: 0.01}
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
    - {label: "d4,grid,flooding,lambda=e^-1,entity,share=0.5,scale=0.25", set: {}}
    # the ideal channel: every agent has every tuple and policy at once (one hop)
    - {label: "d4,centralized,entity,scale=0.25", set: {network.topology: {kind: full, n_agents: 4}, network.channel: {kind: ideal}}}
