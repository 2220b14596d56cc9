"""The simulator against closed forms of the Age of Information (REFERENCES.md conventions).

Convention: within step n an agent sends its policy version n (the step of the snapshot),
deliveries happen at the end of the slot, the agents train at step n; tau_ij(n) = n - m
for the newest complete version m of j held at i. Statistics are time averages over the
steps from a series' first record on (cosim.analytics.aoi_summary).

Each oracle has a long ``slow`` run (2 % tolerance) and a short default run with a looser
tolerance that still rules out the usual mistakes (an off-by-one age convention, a lost
slot per hop or per fragment, collisions not counted).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.analytics import ccdf

BUDGET = 1000  # bits per slot: header 64 + 29 float32 values = 992 bits, one fragment per slot
PER_FRAGMENT = (BUDGET - 64) // 32
assert PER_FRAGMENT == 29 and BUDGET < 64 + 29 * 32 + 64 + 32  # no room for a second one


def bernoulli(p: float) -> dict[str, object]:
    return {"kind": "bernoulli", "p": p, "bits_per_slot": BUDGET}


# --------------------------------------------------------------------------- Bernoulli, k = 1
def check_bernoulli(
    run_net, p: float, steps: int, seed: int, tol_mean: float, tol_ccdf: float
) -> None:  # type: ignore[no-untyped-def]
    """Fresh single-packet policy each step over Bernoulli(p) access (generate-at-will).

    The age resets to 0 at each access step and grows by one per step, so it is the
    backward recurrence time of a Bernoulli process: P(age >= x) = (1 - p)^x, mean
    (1 - p)/p = 1/p - 1.
    """
    r = run_net(steps=steps, seed=seed, channel=bernoulli(p))
    pol = r.stat("policy")
    assert len(pol) == 2  # 0 -> 1 and 1 -> 0
    want = 1.0 / p - 1.0
    np.testing.assert_allclose(pol["mean"].to_numpy(), want, rtol=tol_mean)
    # CCDF: analytics.ccdf gives P(age > x) = P(age >= x + 1) = (1 - p)^(x + 1)
    xs = [x for x in range(60) if (1 - p) ** (x + 1) >= 0.15]
    c = ccdf(r.aoi[r.aoi["kind"] == "policy"], r.steps, xs=xs)
    want_c = (1 - p) ** (c["x"].to_numpy() + 1)
    np.testing.assert_allclose(c["p"].to_numpy(), want_c, rtol=tol_ccdf)
    # E[tau^2] of the geometric age on {0, 1, ..}: (1-p)(2-p)/p^2
    np.testing.assert_allclose(pol["m2"].to_numpy(), (1 - p) * (2 - p) / p**2, rtol=3 * tol_mean)


def test_bernoulli_generate_at_will_short(run_net) -> None:  # type: ignore[no-untyped-def]
    check_bernoulli(run_net, 0.25, 20000, seed=1, tol_mean=0.08, tol_ccdf=0.12)


@pytest.mark.slow
@pytest.mark.parametrize(("p", "steps"), [(0.05, 1_000_000), (0.2, 400_000), (0.5, 200_000)])
def test_bernoulli_generate_at_will_long(run_net, p: float, steps: int) -> None:  # type: ignore[no-untyped-def]
    check_bernoulli(run_net, p, steps, seed=2, tol_mean=0.02, tol_ccdf=0.02)


@pytest.mark.parametrize("p", [0.0, 1.0])
def test_bernoulli_extremes(run_net, p: float) -> None:  # type: ignore[no-untyped-def]
    """p = 1: every step delivers a fresh version (age 0); p = 0: nothing is ever sent."""
    r = run_net(steps=200, channel=bernoulli(p))
    if p == 0.0:
        assert len(r.deliveries) == 0 and r.net.sent_packets == 0 and r.summary.empty
        return
    assert len(r.deliveries) == 2 * 200
    assert (r.deliveries["seq"] == r.deliveries["slot"]).all()  # version = step of sending
    pol = r.stat("policy")
    assert (pol["mean"] == 0).all() and (pol["max"] == 0).all()


# --------------------------------------------------------------------------- slotted ALOHA
def check_aloha(run_net, n: int, p: float, steps: int, full_duplex: bool, tol: float) -> None:  # type: ignore[no-untyped-def]
    """D agents on one shared channel, each transmitting with probability p per slot.

    Receiver r gets sender s's packet iff s transmits, no other neighbour of r transmits
    and (half duplex) r itself is silent: s = p (1-p)^(D-1); full duplex: p (1-p)^(D-2).
    Every transmission carries a fresh single-packet policy, so the age is the Bernoulli(s)
    backward recurrence time: mean 1/s - 1.
    """
    r = run_net(
        steps=steps,
        seed=3,
        channel={"kind": "aloha", "p": p, "bits_per_slot": BUDGET, "full_duplex": full_duplex},
        topology={"kind": "full", "n_agents": n},
    )
    s = p * (1 - p) ** (n - 1 if not full_duplex else n - 2)
    d = r.deliveries
    per_pair = d.groupby(["sender", "receiver"]).size()
    assert len(per_pair) == n * (n - 1)
    assert (d["hops"] == 1).all()  # full graph: nothing is relayed
    rate = per_pair.to_numpy() / r.steps
    np.testing.assert_allclose(rate.mean(), s, rtol=tol)
    np.testing.assert_allclose(rate, s, rtol=3 * tol)
    means = r.stat("policy")["mean"].to_numpy()
    assert len(means) == n * (n - 1)
    np.testing.assert_allclose(means.mean(), 1 / s - 1, rtol=tol)
    np.testing.assert_allclose(means, 1 / s - 1, rtol=3 * tol)
    # a slot never delivers two packets to one receiver (a collision destroys both)
    assert not d.duplicated(["slot", "receiver"]).any()


def test_aloha_short(run_net) -> None:  # type: ignore[no-untyped-def]
    check_aloha(run_net, 3, 0.2, 20000, full_duplex=False, tol=0.05)


def test_aloha_full_duplex_short(run_net) -> None:  # type: ignore[no-untyped-def]
    check_aloha(run_net, 3, 0.2, 20000, full_duplex=True, tol=0.05)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("n", "p", "full_duplex"), [(3, 0.2, False), (5, 0.15, False), (4, 0.25, True)]
)
def test_aloha_long(run_net, n: int, p: float, full_duplex: bool) -> None:  # type: ignore[no-untyped-def]
    check_aloha(run_net, n, p, 200_000, full_duplex=full_duplex, tol=0.02)


# --------------------------------------------------------------------------- k fragments
def fragment_mean_age(k: int, p: float) -> float:
    """Time-average age of a k-fragment non-preemptive transfer over Bernoulli(p) access.

    Each access carries exactly one fragment (it fills the slot). Let the access gaps be
    i.i.d. G ~ Geometric(p) on {1, 2, ..}: E[G] = 1/p, Var[G] = (1-p)/p^2. A version is
    snapshotted at the access that sends its first fragment and completes at the access
    of its k-th fragment, k - 1 gaps later, where it becomes the receiver's newest copy:

    * age right after a completion: A0 = sum of k - 1 gaps, E[A0] = (k - 1)/p;
    * the next version starts at the following access and completes k - 1 gaps after
      that, so the next completion is L = sum of k gaps later, independent of A0:
      E[L] = k/p, E[L^2] = k(1-p)/p^2 + k^2/p^2;
    * over the L steps between completions the age is A0, A0 + 1, ..., A0 + L - 1, so by
      renewal-reward the time average is
      (E[A0 L] + E[L(L-1)/2]) / E[L] = E[A0] + E[L(L-1)] / (2 E[L])
      = (k-1)/p + (1 - p + k)/(2p) - 1/2.

    k = 1 gives 1/p - 1 (the generate-at-will result).
    """
    return (k - 1) / p + (1 - p + k) / (2 * p) - 0.5


def test_fragment_formula_k1_is_generate_at_will() -> None:
    for p in (0.1, 0.37, 0.9):
        assert fragment_mean_age(1, p) == pytest.approx(1 / p - 1)


def check_fragments(run_net, k: int, p: float, steps: int, tol: float) -> None:  # type: ignore[no-untyped-def]
    r = run_net(
        steps=steps,
        seed=4,
        channel=bernoulli(p),
        traffic={"policy_params": PER_FRAGMENT * k, "state_dim": 0, "action_dim": 0},
    )
    pol = r.deliveries[r.deliveries["kind"] == "policy"]
    assert set(pol["count"]) == {k} and (pol["bits"] == 64 + 29 * 32).all()
    assert not pol.duplicated(["slot", "sender"]).any()  # one fragment per access
    means = r.stat("policy")["mean"].to_numpy()
    np.testing.assert_allclose(means, fragment_mean_age(k, p), rtol=tol)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_fragmented_transfer_short(run_net, k: int) -> None:  # type: ignore[no-untyped-def]
    # Regression: a version dated at the slot where the previous one completed (instead of
    # the slot of its own first fragment) adds 1/p = 3.3 steps (+45 % for k = 2, +27 % for
    # k = 3), well outside 8 %.
    check_fragments(run_net, k, 0.3, 20000, tol=0.08)


@pytest.mark.slow
@pytest.mark.parametrize("k", [1, 2, 3])
@pytest.mark.parametrize("p", [0.3, 0.6])
def test_fragmented_transfer_long(run_net, k: int, p: float) -> None:  # type: ignore[no-untyped-def]
    check_fragments(run_net, k, p, 300_000, tol=0.02)


# --------------------------------------------------------------------------- flooding on a line
def line_age(d: int, p: float) -> float:
    """Mean age of node 0's policy at node d of a line, node 0 the only source.

    Node 0 sends a fresh single-fragment version at each of its accesses; every relay sends
    the newest version it holds at its next access (relay_share 1, freshest first).
    Let V_d(n) be the newest version at node d after slot n. V_1(n) = n - B_0(n), with
    B_0 the backward recurrence time of node 0's access process (Geometric on {0, 1, ..},
    mean (1-p)/p). Node d-1 transmitting in slot a sends V_{d-1}(a - 1) (what it held
    before the slot: deliveries happen at the end of a slot), so with a = n - B_{d-1}(n)
    its last access, V_d(n) = V_{d-1}(n - B_{d-1} - 1). Unrolling, the age is
    n - V_d(n) = B_0 + ... + B_{d-1} + (d - 1): d independent recurrence times (one per
    sender's own access process) plus d - 1 one-slot hand-overs, so
    E[age at d] = d (1 - p)/p + (d - 1).

    With a propagation delay of D slots a packet sent in slot a arrives at the end of slot
    a + D, so a = n - D - B_{d-1} and each hop adds D: E = d (1 - p)/p + (d - 1) + d D.
    """
    return d * (1 - p) / p + (d - 1)


def check_line(run_net, n: int, p: float, steps: int, tol: float, delay: int = 0) -> None:  # type: ignore[no-untyped-def]
    r = run_net(
        steps=steps,
        seed=5,
        channel=bernoulli(p),
        topology={"kind": "line", "n_agents": n},
        routing={"kind": "flooding", "relay_share": 1.0},
        traffic={"policy_params": 29, "state_dim": 0, "action_dim": 0, "sources": [0]},
        delay_slots=delay,
    )
    pol = r.stat("policy").sort_values("receiver")
    assert list(pol["origin"]) == [0] * (n - 1)  # only node 0 produces traffic
    assert list(pol["receiver"]) == list(range(1, n))  # and it reaches every node
    # with a propagation delay each of the d hops adds `delay` slots (see line_age)
    want = np.array([line_age(d, p) + d * delay for d in range(1, n)])
    np.testing.assert_allclose(pol["mean"].to_numpy(), want, rtol=tol)
    hops = r.deliveries.groupby("receiver")["hops"].max()
    assert hops.loc[n - 1] == n - 1  # node d hears node 0's policy after d hops


def test_line_flooding_short(run_net) -> None:  # type: ignore[no-untyped-def]
    check_line(run_net, 5, 0.3, 20000, tol=0.06)


@pytest.mark.slow
@pytest.mark.parametrize(("p", "steps"), [(0.3, 300_000), (0.6, 150_000)])
def test_line_flooding_long(run_net, p: float, steps: int) -> None:  # type: ignore[no-untyped-def]
    check_line(run_net, 5, p, steps, tol=0.02)


def test_line_flooding_with_delay_short(run_net) -> None:  # type: ignore[no-untyped-def]
    # Regression: when a relay selected without first applying deliveries already due
    # (nothing else pending), node 2's mean was 12.6-12.8 instead of 11.67 (p 0.3, delay 3).
    check_line(run_net, 3, 0.3, 40000, tol=0.04, delay=3)


@pytest.mark.slow
def test_line_flooding_with_delay_long(run_net) -> None:  # type: ignore[no-untyped-def]
    check_line(run_net, 4, 0.3, 200_000, tol=0.02, delay=3)


# --------------------------------------------------------------------------- ideal channel
@pytest.mark.parametrize("n", [2, 4])
def test_ideal_channel_zero_age_full_availability(run_net, n: int) -> None:  # type: ignore[no-untyped-def]
    """The paper's centralized training: every age is 0 and every global tuple arrives."""
    steps, window = 300, 50
    r = run_net(
        steps=steps,
        channel={"kind": "ideal"},
        topology={"kind": "line", "n_agents": n},  # ignored: the ideal channel is a bus
        schedule={"kind": "alternate"},
        traffic={"policy_params": 986, "state_dim": 6, "action_dim": 2},
        aoi={"replay_window": window},
    )
    s = r.summary
    for kind in ("policy", "data", "global"):
        part = s[s["kind"] == kind]
        assert len(part) == (n * (n - 1) if kind != "global" else n)
        assert (part["mean"] == 0).all() and (part["max"] == 0).all(), kind
        assert (part["steps"] == steps).all(), kind  # defined from step 0 on
    assert r.net.availability(steps) == [1.0] * n
    assert (r.deliveries["hops"] == 1).all()  # a bus: no relaying
    # Delta^i(n): the replay window holds the newest `window` global tuples, so once it is
    # full the oldest sample is window - 1 steps old
    from cosim.analytics import expand

    e = expand(r.aoi[r.aoi["kind"] == "replay"], steps)
    assert e.shape[1] == n
    np.testing.assert_array_equal(
        e.iloc[:window].to_numpy(), np.arange(window)[:, None].repeat(n, 1)
    )
    assert (e.iloc[window:] == window - 1).all().all()


@pytest.mark.parametrize(("k", "delay"), [(1, 0), (1, 2), (4, 2), (4, 5), (4, 9)])
def test_ideal_channel_with_delay(run_net, k: int, delay: int) -> None:  # type: ignore[no-untyped-def]
    """Sent in the first slot of step n, delivered at the end of slot nk + delay, i.e. in
    step n + delay // k: the age is delay // slots_per_step, from step delay // k on."""
    steps = 120
    r = run_net(
        steps=steps,
        channel={"kind": "ideal"},
        topology={"kind": "full", "n_agents": 3},
        schedule={"kind": "alternate"},
        traffic={"policy_params": 100, "state_dim": 2, "action_dim": 1},
        slots_per_step=k,
        delay_slots=delay,
    )
    age = delay // k
    for kind in ("policy", "data", "global"):
        part = r.stat(kind)
        assert len(part) > 0
        assert (part["mean"] == age).all() and (part["max"] == age).all(), kind
        assert (part["steps"] == steps - age).all(), kind
    pol = r.deliveries[r.deliveries["kind"] == "policy"]
    assert ((pol["slot"] - delay) // k == pol["seq"]).all()
