# What-if: a shared medium. 4 agents contend with slotted ALOHA (transmit probability
# 0.25); a packet gets through only if no other agent sent in that slot, so the per-pair
# success rate is p(1-p)^3 ~ 0.105 and the mean single-packet policy age 1/s - 1.
name: whatif-aloha4
seed: 0
steps: 20000
network:
  topology: {kind: full, n_agents: 4}
  channel: {kind: aloha, p: 0.25, bits_per_slot: 15000}
  routing: {kind: none}
  schedule: {kind: alternate, tuples_per_batch: 33}
traffic: {policy_params: 986, state_dim: 6, action_dim: 2}
