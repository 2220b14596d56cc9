# CI-sized version of ../whatif_aloha.yaml
name: tiny-whatif-aloha4
seed: 0
steps: 300
network:
  topology: {kind: full, n_agents: 4}
  channel: {kind: aloha, p: 0.25, bits_per_slot: 15000}
  routing: {kind: none}
  schedule: {kind: alternate, tuples_per_batch: 33}
traffic: {policy_params: 986, state_dim: 6, action_dim: 2}
