# CI-sized version of ../whatif_bursty_outage.yaml
name: tiny-whatif-bursty-outage
seed: 0
steps: 300
network:
  topology: {kind: ring, n_agents: 4}
  channel: {kind: gilbert_elliott, p_good_to_bad: 0.02, p_bad_to_good: 0.2, loss_good: 0.05, loss_bad: 0.9, bits_per_slot: 15000}
  routing: {kind: flooding}
  schedule: {kind: share, policy_share: 0.5}
  delay_slots: 2
  outages:
    - {node: 1, start: 100, end: 200}
traffic: {policy_params: 986, state_dim: 6, action_dim: 2}
