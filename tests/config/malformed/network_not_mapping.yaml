# expect: network
name: malformed
seed: 0
steps: 5
traffic: {policy_params: 100, state_dim: 6, action_dim: 2}
network: full
