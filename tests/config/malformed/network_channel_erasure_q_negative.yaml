# expect: network.channel.q
name: malformed
seed: 0
steps: 5
traffic: {policy_params: 100, state_dim: 6, action_dim: 2}
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: erasure, q: -0.2}
