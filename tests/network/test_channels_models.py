"""Channel models other than Bernoulli: erasure (with/without ack), Gilbert-Elliott,
outages, propagation delay, and the per-slot bit budget."""

from __future__ import annotations

import numpy as np
import pytest

BIG = 15000  # room for a retransmission and a new 992-bit policy packet in one slot


# --------------------------------------------------------------------------- erasure
def test_erasure_delivers_a_fraction_q_independently(run_net) -> None:  # type: ignore[no-untyped-def]
    q, steps = 0.6, 8000
    r = run_net(
        steps=steps,
        seed=11,
        channel={"kind": "erasure", "q": q, "bits_per_slot": 1000},
        topology={"kind": "full", "n_agents": 3},
    )
    assert r.net.sent_packets == 3 * steps  # erasure: everyone sends every slot
    d = r.deliveries
    rate = d.groupby(["sender", "receiver"]).size().to_numpy() / steps
    assert len(rate) == 6
    np.testing.assert_allclose(rate, q, rtol=0.04)
    # each packet reaches each of the two neighbours independently
    per_packet = d.groupby(["sender", "slot"]).size()
    both = (per_packet == 2).sum() / (3 * steps)
    assert both == pytest.approx(q * q, rel=0.06)
    assert (d["new"]).all()  # fresh versions every slot, no duplicates without ack


def erasure_run(run_net, ack: bool, q: float, retries: int, steps: int = 6000):  # type: ignore[no-untyped-def]
    return run_net(
        steps=steps,
        seed=12,
        channel={
            "kind": "erasure",
            "q": q,
            "bits_per_slot": BIG,
            "ack": ack,
            "max_retries": retries,
        },
        topology={"kind": "full", "n_agents": 3},
    )


def missed_fraction(r) -> float:  # type: ignore[no-untyped-def]
    """Fraction of (sender, version, receiver) never delivered (versions = every step)."""
    d = r.deliveries
    got = d.drop_duplicates(["sender", "seq", "receiver"]).groupby(["sender", "receiver"]).size()
    return 1.0 - got.to_numpy().mean() / r.steps


def test_erasure_ack_retransmits_up_to_max_retries(run_net) -> None:  # type: ignore[no-untyped-def]
    q, R = 0.5, 2
    plain = erasure_run(run_net, False, q, R)
    acked = erasure_run(run_net, True, q, R)
    # without ack a packet is lost to a receiver with probability 1 - q; with ack only if
    # all 1 + R tries miss it: (1 - q)^(1 + R)
    assert missed_fraction(plain) == pytest.approx(1 - q, abs=0.02)
    assert missed_fraction(acked) == pytest.approx((1 - q) ** (1 + R), abs=0.02)
    originals = 3 * acked.steps
    extra = (acked.net.sent_packets - originals) / originals
    assert 0.5 < extra <= R  # retransmissions happen, and at most R per packet
    d = acked.deliveries
    # a packet is on the air at most 1 + R times, so a receiver hears it at most 1 + R times
    tx = d.groupby(["sender", "seq"])["slot"].nunique()
    assert tx.max() == 1 + R
    assert d.groupby(["sender", "seq", "receiver"]).size().max() <= 1 + R
    # a retransmission carries the old version, and repeats are never news
    assert (~d["new"]).any()
    assert not d[d["new"]].duplicated(["sender", "seq", "receiver"]).any()
    assert ((d["slot"] - d["seq"]) <= R).all()


def test_erasure_ack_retransmits_only_while_someone_still_misses(run_net) -> None:  # type: ignore[no-untyped-def]
    q, R = 0.5, 2
    acked = erasure_run(run_net, True, q, R)
    # retransmission t (1..R) happens iff one of the two receivers has missed all t tries
    # so far: expected extra transmissions per packet sum_t 1 - (1 - (1 - q)^t)^2 = 1.1875;
    # deciding on the latest try alone gives sum_t (1 - q^2)^t = 1.3125 (measured 1.313)
    originals = 3 * acked.steps
    extra = (acked.net.sent_packets - originals) / originals
    want = sum(1 - (1 - (1 - q) ** t) ** 2 for t in range(1, R + 1))
    assert extra == pytest.approx(want, rel=0.05)


def test_erasure_ack_single_receiver_retransmission_count(run_net) -> None:  # type: ignore[no-untyped-def]
    q, R = 0.5, 3
    r = run_net(
        steps=6000,
        seed=18,
        channel={"kind": "erasure", "q": q, "bits_per_slot": BIG, "ack": True, "max_retries": R},
    )
    # one receiver: retransmission t happens iff the first t tries all missed
    extra = (r.net.sent_packets - 2 * r.steps) / (2 * r.steps)
    assert extra == pytest.approx(sum((1 - q) ** t for t in range(1, R + 1)), rel=0.05)
    assert missed_fraction(r) == pytest.approx((1 - q) ** (1 + R), abs=0.01)


def test_erasure_ack_with_zero_retries_is_plain_erasure(run_net) -> None:  # type: ignore[no-untyped-def]
    acked = erasure_run(run_net, True, 0.5, 0, steps=2000)
    assert acked.net.sent_packets == 3 * 2000
    assert acked.deliveries["new"].all()


# --------------------------------------------------------------------------- Gilbert-Elliott
def ge_expectations(a: float, b: float, lg: float, lb: float, every: int) -> tuple[float, float]:
    """Loss rate and P(loss | the previous use of the link, ``every`` slots earlier, lost)."""
    P = np.array([[1 - a, a], [b, 1 - b]])  # states: good, bad
    pi = np.array([b, a]) / (a + b)
    loss = np.array([lg, lb])
    Pk = np.linalg.matrix_power(P, every)
    rate = float(pi @ loss)
    joint = float(sum(pi[s] * loss[s] * Pk[s, t] * loss[t] for s in range(2) for t in range(2)))
    return rate, joint / rate


def link_losses(r, sender: int, receiver: int, every: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    d = r.deliveries
    ok = np.zeros(r.steps * every, dtype=bool)
    ok[d[(d["sender"] == sender) & (d["receiver"] == receiver)]["slot"].to_numpy()] = True
    return ~ok[::every]  # the link is used once per step (first slot)


@pytest.mark.parametrize(
    ("a", "b", "lg", "lb", "every", "steps"),
    [(0.05, 0.3, 0.0, 1.0, 1, 25000), (0.1, 0.2, 0.1, 0.8, 3, 20000)],
)
def test_gilbert_elliott_loss_rate_and_burstiness(run_net, a, b, lg, lb, every, steps) -> None:  # type: ignore[no-untyped-def]
    r = run_net(
        steps=steps,
        seed=13,
        slots_per_step=every,
        channel={
            "kind": "gilbert_elliott",
            "p_good_to_bad": a,
            "p_bad_to_good": b,
            "loss_good": lg,
            "loss_bad": lb,
            "bits_per_slot": 1000,
        },
    )
    rate, cond = ge_expectations(a, b, lg, lb, every)
    for s, rcv in ((0, 1), (1, 0)):
        lost = link_losses(r, s, rcv, every)
        assert lost.mean() == pytest.approx(rate, rel=0.1)
        after_loss = lost[1:][lost[:-1]]
        assert after_loss.mean() == pytest.approx(cond, rel=0.1)
        assert after_loss.mean() > lost.mean() + 0.1  # bursty: losses cluster
    # the two directions are separate chains: their loss sequences are not the same
    assert (link_losses(r, 0, 1, every) != link_losses(r, 1, 0, every)).mean() > 0.05


# --------------------------------------------------------------------------- outages
def test_node_outage_window(run_net) -> None:  # type: ignore[no-untyped-def]
    r = run_net(
        steps=600,
        seed=14,
        channel={"kind": "bernoulli", "p": 0.5, "bits_per_slot": 1000},
        topology={"kind": "full", "n_agents": 3},
        outages=[{"node": 1, "start": 100, "end": 300}],
    )
    d = r.deliveries
    inside = d[(d["slot"] >= 100) & (d["slot"] < 300)]
    outside = d[(d["slot"] < 100) | (d["slot"] >= 300)]
    assert not ((inside["receiver"] == 1) | (inside["sender"] == 1)).any()
    assert len(inside) > 100  # 0 <-> 2 carry on
    assert ((outside["receiver"] == 1).sum() > 100) and ((outside["sender"] == 1).sum() > 100)
    # node 1 sends again right after the window: a fresh version, not one dated in it
    back = d[(d["sender"] == 1) & (d["slot"] >= 300)]
    assert (back["seq"] >= 300).all()
    # its view of the others freezes during the outage: age grows to about 200 steps
    pol = r.stat("policy", receiver=1)
    assert (pol["max"] >= 195).all()


def test_link_outage_window(run_net) -> None:  # type: ignore[no-untyped-def]
    r = run_net(
        steps=600,
        seed=15,
        channel={"kind": "bernoulli", "p": 0.5, "bits_per_slot": 1000},
        topology={"kind": "full", "n_agents": 3},
        outages=[{"link": [2, 0], "start": 100, "end": 300}],
    )
    d = r.deliveries
    inside = d[(d["slot"] >= 100) & (d["slot"] < 300)]
    pairs = set(zip(inside["sender"], inside["receiver"], strict=True))
    assert pairs == {(0, 1), (1, 0), (1, 2), (2, 1)}  # both directions of 0-2 are down
    outside = d[d["slot"] >= 300]
    assert {(0, 2), (2, 0)} <= set(zip(outside["sender"], outside["receiver"], strict=True))


# --------------------------------------------------------------------------- delay
def test_propagation_delay_shifts_every_delivery(run_net) -> None:  # type: ignore[no-untyped-def]
    kw = dict(steps=3000, seed=16, channel={"kind": "bernoulli", "p": 0.4, "bits_per_slot": 1000})
    base = run_net(**kw)
    late = run_net(**kw, delay_slots=3)
    cols = ["receiver", "origin", "sender", "seq", "fragment", "hops", "bits", "new"]
    b = base.deliveries
    b = b[b["slot"] + 3 < 3000].assign(slot=lambda x: x["slot"] + 3)
    l_ = late.deliveries
    assert len(l_) == len(b) > 1000
    assert (l_[["slot", *cols]].to_numpy() == b[["slot", *cols]].to_numpy()).all()
    # the AoI records move by the delay (one slot per step), with the same versions
    a0 = base.aoi[base.aoi["step"] + 3 < 3000]
    a3 = late.aoi
    assert (a3["step"].to_numpy() == a0["step"].to_numpy() + 3).all()
    assert (a3["ref"].to_numpy() == a0["ref"].to_numpy()).all()
    m0 = base.stat("policy")["mean"].to_numpy()
    m3 = late.stat("policy")["mean"].to_numpy()
    np.testing.assert_allclose(m3, m0 + 3, atol=0.02)


# --------------------------------------------------------------------------- budget
@pytest.mark.parametrize(
    "channel",
    [
        {"kind": "bernoulli", "p": 1.0},
        {"kind": "erasure", "q": 1.0},
        {"kind": "erasure", "q": 0.7, "ack": True, "max_retries": 2},
        {"kind": "gilbert_elliott"},
        {"kind": "aloha", "p": 0.3, "full_duplex": True},
    ],
    ids=lambda c: c["kind"] + ("-ack" if c.get("ack") else ""),
)
def test_bits_per_slot_is_never_exceeded(run_net, channel) -> None:  # type: ignore[no-untyped-def]
    bits = 4000
    r = run_net(
        steps=400,
        seed=17,
        channel={**channel, "bits_per_slot": bits},
        topology={"kind": "line", "n_agents": 4},
        schedule={"kind": "alternate", "tuples_per_batch": 5},
        traffic={"policy_params": 300, "state_dim": 6, "action_dim": 2},
    )
    d = r.deliveries
    assert len(d) > 200
    per_slot = d.groupby(["slot", "sender", "receiver"])["bits"].sum()
    assert per_slot.max() <= bits
    assert r.net.sent_bits <= bits * 4 * 400
    # a policy of 300 values over 4000-bit slots: ceil(300 / 123) = 3 fragments
    assert set(d[d["kind"] == "policy"]["count"]) == {3}
    assert (d["hops"] <= 3).all()  # a line of 4 nodes: at most 3 hops
    if channel["kind"] in ("bernoulli", "erasure") and channel.get("q", 1.0) == 1.0:
        # lossless: the per-slot load is exactly what was sent
        assert per_slot.groupby(level=[0, 1]).max().sum() == r.net.sent_bits
