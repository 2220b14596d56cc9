# CI-sized version of ../whatif_line_flooding.yaml
name: tiny-whatif-line8-flooding
seed: 0
steps: 300
network:
  topology: {kind: line, n_agents: 8}
  channel: {kind: bernoulli, p: e^-2, bits_per_slot: 15000}
  # round_robin: with the default freshest-first, relays always prefer the nearest
  # origins (their versions are the newest) and policies from 4+ hops away never arrive.
  routing: {kind: flooding, relay_order: round_robin, relay_share: 0.5, prune: true}
  schedule: {kind: alternate, tuples_per_batch: 33}
traffic: {policy_params: 986, state_dim: 6, action_dim: 2}
