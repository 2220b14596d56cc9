# The built-in default scenario (`cosim run` with no file): the paper's Experiment 2
# network at lambda = e^-4, network only.
name: default-exp2-e4-network
seed: 0
steps: 37500
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: 0.0183, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 33}
traffic: {policy_params: 986, state_dim: 6, action_dim: 2}
