# expect: network.topology.kind
name: malformed
seed: 0
steps: 5
traffic: {policy_params: 100, state_dim: 6, action_dim: 2}
network:
  topology: {kind: geometric, n_agents: 5, radius: 0.01}
  channel: {kind: bernoulli, p: 0.5, bits_per_slot: 15000}
