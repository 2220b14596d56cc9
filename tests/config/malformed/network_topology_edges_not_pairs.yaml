# expect: network.topology.edges[0]
name: malformed
seed: 0
steps: 5
traffic: {policy_params: 100, state_dim: 6, action_dim: 2}
network:
  topology: {kind: edges, n_agents: 3, edges: [[0, 1, 2]]}
  channel: {kind: bernoulli, p: 0.5, bits_per_slot: 15000}
