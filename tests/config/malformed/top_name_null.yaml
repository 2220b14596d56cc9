# expect: name
name:
seed: 0
steps: 5
traffic: {policy_params: 100, state_dim: 6, action_dim: 2}
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: 0.5, bits_per_slot: 15000}
