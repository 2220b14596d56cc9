# expect: network.channel.loss_bad
name: malformed
seed: 0
steps: 5
traffic: {policy_params: 100, state_dim: 6, action_dim: 2}
network:
  topology: {kind: full, n_agents: 2}
  channel: {kind: gilbert_elliott, loss_bad: 2}
