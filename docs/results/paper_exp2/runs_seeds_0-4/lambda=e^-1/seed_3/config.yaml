name: paper-exp2
seed: 3
steps: 37500
network:
  topology:
    kind: full
    n_agents: 2
    rows: null
    cols: null
    radius: 0.35
    placement_seed: 0
    edges: []
    allow_disconnected: false
  channel: {kind: bernoulli, p: 0.36787944117144233, bits_per_slot: 15000}
  routing: {kind: flooding, relay_order: freshest, relay_share: 0.5, prune: true,
    relay_max_age: 1000}
  schedule: {kind: alternate, tuple_order: newest, tuple_queue: 1000, tuples_per_batch: 75}
  encoding: {value: float32, header_bits: 64}
  slots_per_step: 1
  delay_slots: 0
  outages: []
  record_deliveries: true
  engine: auto
task:
  kind: spread
  n_agents: 2
  n_landmarks: 3
  horizon: 25
  max_displacement: 0.1
  coordination: true
  reset_agents: true
  observation: [landmarks, others]
learner:
  kind: 3dpg
  device: cpu
  replay_capacity: 20000
  actor:
    hidden: [64, 8]
    activation: gelu
    init: glorot_uniform
    out_init: 0.01
  critic:
    hidden: [1024, 64]
    activation: gelu
    init: glorot_uniform
    out_init: 0.0
  optimizer: {name: adam, schedule: paper, actor_lr: 0.0024787521766663585, critic_lr: 0.0024787521766663585,
    decay_steps: 1000.0, beta1: 0.9, beta2: 0.999, eps: 1.0e-07, momentum: 0.0}
  exploration: {kind: ou, sigma: 0.25, theta: 0.1, mu: 0.0, dt: 0.01, decay: 1.0,
    sigma_min: 0.0, reset: epoch}
  gamma: 0.9
  tau: 0.01
  batch_size: 128
  learning_starts: 1280
  actor_preact_reg: 0.0
  critic_state_columns: null
train: {eval_every: 50, eval_episodes: 5, threads: 1, checkpoint_every: 100}
aoi: {replay_window: 20000}
