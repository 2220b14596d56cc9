# CI-sized version of ../whatif_grid_flooding.yaml
name: tiny-whatif-grid4x4-flooding
seed: 0
steps: 300
network:
  topology: {kind: grid, n_agents: 16, rows: 4, cols: 4}
  channel: {kind: bernoulli, p: e^-1, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: alternate, tuples_per_batch: 33}
traffic: {policy_params: 986, state_dim: 6, action_dim: 2}
