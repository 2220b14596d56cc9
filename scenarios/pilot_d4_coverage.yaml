# Pilot for many-agent learning: 4 agents, 4 landmarks, the coverage reward, the ideal
# channel (centralized), 1500 epochs. Does a 4-agent task learn within the paper's budget,
# and against which baselines? (docs/results/README.md, "Beyond two agents")
#   cosim run scenarios/pilot_d4_coverage.yaml --out runs/pilot_d4
#   cosim report runs/pilot_d4 --out runs/pilot_d4/report --eval-episodes 200
name: pilot-d4-coverage
seed: 0
steps: 37500
network:
  topology: {kind: full, n_agents: 4}
  channel: {kind: ideal}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 75}
task:
  {kind: spread, n_agents: 4, n_landmarks: 4, horizon: 25, coordination: false,
   observation: [landmarks, others]}
learner: {kind: 3dpg, critic: {hidden: [256, 64]}}
train: {eval_every: 50, eval_episodes: 5, checkpoint_every: 100}
