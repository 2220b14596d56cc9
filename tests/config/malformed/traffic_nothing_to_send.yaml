# expect: traffic.policy_params
name: malformed
seed: 0
steps: 5
traffic: {policy_params: 0, state_dim: 0, action_dim: 0}
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: bernoulli, p: 0.5, bits_per_slot: 15000}
