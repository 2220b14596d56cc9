"""Entity (attention) actors: the batched pass against torch's own attention modules, set
invariance, the learners' gradients against the plain reference, policy vectors, configs
and a scenario run."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from learner_batches import KINDS, assert_clip_step_matches_reference, make

from channels.fields import FieldError
from learners import MaddpgConfig, NetConfig, ThreeDpgConfig, build_learners
from learners.config import DdpgConfig
from learners.conformance import check_learners
from learners.entity import EntityLayout, EntityPass
from learners.nets import squash
from learners.reference import PlainLoop, ReferenceUpdate

SETS = ((0, 2), (4, 1))  # 2 points, then 1 point, in a local state of 6 numbers


def entity_net(**kw: object) -> NetConfig:
    base: dict[str, object] = dict(kind="entity", sets=(0, 2, 4, 1), width=8, layers=2, heads=2)
    base.update(kw)
    return NetConfig(**base)


def random_rows(layout: EntityLayout, t: int, seed: int) -> torch.Tensor:
    """Rows with every parameter away from its initial value (gains, biases, token)."""
    g = torch.Generator().manual_seed(seed)
    return torch.randn(t, layout.n_params, generator=g) * 0.5


def torch_modules_forward(layout: EntityLayout, row: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """The same actor built from torch.nn.MultiheadAttention, LayerNorm and Linear, one
    sample at a time: an implementation independent of the batched einsum-free pass."""
    p = {k: v[0] for k, v in layout.views(row.unsqueeze(0)).items()}
    w = layout.width
    out = []
    for sample in x:
        tokens = [p["me"].reshape(1, w)]
        for s, (o, c) in enumerate(layout.sets):
            pts = sample[o : o + 2 * c].reshape(c, 2)
            feats = torch.cat([pts, (pts**2).sum(1, keepdim=True)], 1)
            tokens.append(feats @ p[f"embed{s}.w"] + p[f"embed{s}.b"].reshape(-1))
        z = torch.cat(tokens).unsqueeze(0)
        for k in range(layout.layers):
            mha = torch.nn.MultiheadAttention(w, layout.heads, batch_first=True)
            with torch.no_grad():
                mha.in_proj_weight.copy_(p[f"l{k}.qkv.w"].T)
                qb, vb = p[f"l{k}.q.b"].reshape(-1), p[f"l{k}.v.b"].reshape(-1)
                mha.in_proj_bias.copy_(torch.cat([qb, torch.zeros(w), vb]))
                mha.out_proj.weight.copy_(p[f"l{k}.proj.w"].T)
                mha.out_proj.bias.copy_(p[f"l{k}.proj.b"].reshape(-1))
            u = F.layer_norm(z, (w,), p[f"l{k}.ln1.g"].reshape(-1), p[f"l{k}.ln1.b"].reshape(-1))
            z = z + mha(u, u, u, need_weights=False)[0]
            u = F.layer_norm(z, (w,), p[f"l{k}.ln2.g"].reshape(-1), p[f"l{k}.ln2.b"].reshape(-1))
            hid = F.gelu(u @ p[f"l{k}.ff1.w"] + p[f"l{k}.ff1.b"].reshape(-1))
            z = z + hid @ p[f"l{k}.ff2.w"] + p[f"l{k}.ff2.b"].reshape(-1)
        me = F.layer_norm(z[0, 0], (w,), p["out.ln.g"].reshape(-1), p["out.ln.b"].reshape(-1))
        out.append(me @ p["head.w"] + p["head.b"].reshape(-1))
    return torch.stack(out)


def test_the_batched_pass_equals_torch_attention_modules() -> None:
    layout = EntityLayout(SETS, width=8, layers=2, heads=2, n_out=3)
    rows = random_rows(layout, 3, seed=1)
    x = torch.randn(3, 5, 6, generator=torch.Generator().manual_seed(2))
    got = layout.pre_output(rows, x)
    for t in range(3):
        want = torch_modules_forward(layout, rows[t], x[t])
        assert torch.allclose(got[t], want, atol=1e-5), t


def test_the_action_does_not_depend_on_the_order_within_a_set() -> None:
    layout = EntityLayout(((0, 4), (8, 3)), width=16, layers=2, heads=4, n_out=2)
    rows = random_rows(layout, 1, seed=3)
    x = torch.randn(1, 6, 14, generator=torch.Generator().manual_seed(4))
    landmarks = x[..., :8].reshape(1, 6, 4, 2)[:, :, [2, 0, 3, 1]].reshape(1, 6, 8)
    others = x[..., 8:].reshape(1, 6, 3, 2)[:, :, [1, 2, 0]].reshape(1, 6, 6)
    shuffled = torch.cat([landmarks, others], -1)
    assert torch.allclose(layout.pre_output(rows, x), layout.pre_output(rows, shuffled), atol=1e-5)
    # but which set a point is in matters, and so does where it is
    swapped = x.clone()
    swapped[..., 6:8], swapped[..., 8:10] = x[..., 8:10], x[..., 6:8]
    got, got_swapped = layout.pre_output(rows, x), layout.pre_output(rows, swapped)
    assert not torch.allclose(got, got_swapped, atol=1e-3)
    moved = x.clone()
    moved[..., 0] += 0.5
    assert not torch.allclose(layout.pre_output(rows, x), layout.pre_output(rows, moved), atol=1e-3)


@pytest.mark.parametrize("output", ["tanh", "clip"])
def test_the_pass_backward_is_autograd_of_its_forward_with_the_penalty(output: str) -> None:
    layout = EntityLayout(SETS, width=8, layers=1, heads=2, n_out=2)
    rows = random_rows(layout, 4, seed=5)
    grads = torch.zeros(2, layout.n_params)
    p = EntityPass(layout, rows, 7, 6, n_back=2, grads=grads, keep_pre=True, out_act=output)
    p.x.copy_(torch.randn(4, 7, 7, generator=torch.Generator().manual_seed(6)))
    p.forward()
    g_out = torch.randn(2, 7, 2, generator=torch.Generator().manual_seed(7))
    p.pre_grad_scale = torch.tensor([0.3, 0.1]).view(2, 1, 1)
    p.backward(g_out)
    w = rows[:2].clone().requires_grad_(True)
    z = layout.pre_output(w, p.x[:2, :, :6])
    loss = (squash(output, z) * g_out).sum() + 0.5 * (p.pre_grad_scale * z**2).sum()
    (want,) = torch.autograd.grad(loss, w)
    assert torch.allclose(grads, want, atol=1e-6)
    assert torch.allclose(p.pre, layout.pre_output(rows, p.x[..., :6]), atol=1e-6)
    assert torch.allclose(p.out, squash(output, p.pre))
    if output == "clip":  # the edge and the inside of the box both occur
        assert (p.out.abs() == 1).any() and (p.out.abs() < 1).any()


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize(("obs", "act"), [([6, 6], [2, 2]), ([6, 7, 6], [1, 2, 2])])
def test_gradients_match_the_plain_reference(kind: str, obs: list[int], act: list[int]) -> None:
    ln = make(KINDS[kind], obs, act, actor=entity_net(), actor_preact_reg=0.2)
    assert isinstance(ln.actor_layout, EntityLayout)
    ref = ReferenceUpdate(ln, kind)
    actors, critics = ln.actors.clone(), ln.critics.clone()
    ln.train_step()
    for i in range(ln.n_agents):
        gc = ref.critic_grad(actors, critics, i)
        ga = ref.actor_grad(actors, ln.critics[0, i], i)
        assert torch.allclose(ln.critic_opt.grad[i], gc, rtol=1e-4, atol=1e-6), (kind, i)
        assert torch.allclose(ln.actor_opt.grad[i], ga, rtol=1e-4, atol=1e-5), (kind, i)
        assert ga.abs().sum() > 0


@pytest.mark.parametrize("kind", ["3dpg", "maddpg"])
def test_clip_output_gradients_match_the_plain_reference(kind: str) -> None:
    # the glorot head (no out_init) puts about 40 % of the actions on the box's edge
    ln = make(KINDS[kind], [6, 7, 6], [1, 2, 2], actor=entity_net(), actor_output="clip")
    assert_clip_step_matches_reference(ln, kind, atol=1e-5)


def test_the_plain_loop_takes_the_same_steps_with_entity_actors() -> None:
    ln = make(ThreeDpgConfig, [6, 6], [2, 2], seed=9, actor=entity_net())
    plain = PlainLoop(ln, seed=0)
    start = ln.actors.clone()
    for _ in range(3):
        ln.train_step()
        plain.train_step()
    # looser than the MLP's 1e-5: Adam divides by the gradient's own size, so a parameter
    # whose gradient is at rounding level (1e-6 against a largest 25 here) moves by it
    assert torch.allclose(plain.actors, ln.actors, atol=1e-4)
    assert not torch.allclose(ln.actors[0], start[0], atol=1e-3)


def test_policy_vectors_hold_every_parameter_but_the_padded_actions() -> None:
    ln = make(ThreeDpgConfig, [6, 6, 6], [1, 2, 2], actor=entity_net())
    layout = ln.actor_layout
    assert isinstance(layout, EntityLayout)
    assert ln.n_policy_params(1) == layout.n_params == entity_net().entity_params(2)
    assert ln.n_policy_params(0) == layout.n_params - (layout.width + 1)
    vec = ln.policy_params(0)
    ln.set_peer_policy(2, 0, vec * 0.5)
    assert np.allclose(ln.peer_policy(2, 0), vec * 0.5)
    # agent 0's padded action column stays zero in every row, online, target and copies,
    # through training
    for _ in range(3):
        ln.train_step()
    pad = sorted(set(range(layout.n_params)) - set(ln.real_index[0].tolist()))
    assert len(pad) == layout.width + 1
    assert torch.count_nonzero(ln.actors[:, :, 0][..., pad]) == 0
    assert torch.count_nonzero(ln.actors[:, :, 1][..., pad]) > 0  # agent 1 uses that column


def test_entity_learners_pass_the_learner_conformance_checks() -> None:
    check_learners(
        ThreeDpgConfig(actor=entity_net(), batch_size=8, learning_starts=8, replay_capacity=64),
        obs_dims=(6, 7),
        act_dims=(2, 1),
    )


@pytest.mark.parametrize(
    ("net", "field", "words"),
    [
        (dict(kind="entity", sets=(0, 2, 4)), "sets", "pairs"),
        (dict(kind="entity", sets=(0, 0)), "sets", ">= 1 point"),
        (dict(kind="entity", sets=(0, 2), width=6, heads=4), "heads", "divide"),
        (dict(sets=(0, 2)), "sets", "only an entity"),
        (dict(width=16), "width", "only an entity"),
        (dict(heads=2), "heads", "only an entity"),
    ],
)
def test_bad_entity_configs_name_the_field(net: dict, field: str, words: str) -> None:
    with pytest.raises(FieldError) as err:
        NetConfig(**net)
    assert err.value.path == field and words in str(err.value)


def test_the_critic_cannot_be_an_entity_network() -> None:
    with pytest.raises(FieldError, match="the critic is an mlp"):
        MaddpgConfig(critic=NetConfig(kind="entity", sets=(0, 2)))


def test_sets_beyond_the_local_state_are_refused() -> None:
    with pytest.raises(ValueError, match="beyond a local state of 5 numbers"):
        build_learners(DdpgConfig(actor=entity_net()), [5], [2], 0)


def test_a_scenario_with_sets_beyond_the_task_observation_is_refused() -> None:
    from cosim.scenario import ConfigError, load_scenario

    sets = "learner.actor={kind: entity, sets: [0, 4, 8, 9]}"
    with pytest.raises(ConfigError) as err:
        load_scenario("scenarios/tiny/multihop_split_d4.yaml", [sets])
    assert "learner.actor.sets" in str(err.value) and "beyond" in str(err.value)
    ok = load_scenario(
        "scenarios/tiny/multihop_split_d4.yaml",
        ["learner.actor={kind: entity, sets: [0, 4, 8, 3], width: 8, heads: 2}"],
    )
    assert ok.learner.actor.set_pairs == ((0, 4), (8, 3))


def test_the_memory_estimate_counts_the_entity_actors_towers() -> None:
    from cosim.resources import memory_needs
    from cosim.scenario import load_scenario

    path = "scenarios/tiny/multihop_split_d4.yaml"
    actor = "learner.actor={kind: entity, sets: [0, 4, 8, 3], width: 32}"
    needs = {n.what: n for n in memory_needs(load_scenario(path, [actor]))}
    entity = needs["the entity actors' activations"]
    assert entity.key == "learner.actor.width"
    # 3DPG: 2 D^2 towers of batch 16, 8 tokens, 14 buffers of width 32, float32
    assert entity.nbytes == 4 * (2 * 16) * 16 * 8 * 14 * 32
    maddpg = load_scenario(path, [actor, "learner.kind=maddpg"])
    m = {n.what: n for n in memory_needs(maddpg)}["the entity actors' activations"]
    assert m.nbytes == entity.nbytes * (4 + 16) // 32
    plain = {n.what for n in memory_needs(load_scenario(path))}
    assert "the entity actors' activations" not in plain


def test_a_tiny_run_with_entity_actors_trains_and_repeats(tmp_path) -> None:
    """A 4-agent grid with flooding: the entity actors' policies travel over the network in
    fragments of their own size, the agents train, and the same seed repeats the run."""
    import math

    import pandas as pd

    from cosim.runner import run_to_dir
    from cosim.scenario import load_scenario

    actor = "learner.actor={kind: entity, sets: [0, 4, 8, 3], width: 8, heads: 2, out_init: 0.01}"
    sc = load_scenario("scenarios/tiny/multihop_split_d4.yaml", [actor])
    runs = [tmp_path / "a", tmp_path / "b"]
    summaries = [run_to_dir(sc, out, progress=False) for out in runs]
    epochs = [pd.read_parquet(out / "epochs.parquet") for out in runs]
    pd.testing.assert_frame_equal(epochs[0], epochs[1])
    assert summaries[0]["train_s"] > 0
    start = build_learners(sc.learner, [14] * 4, [2] * 4, sc.seed).actors
    trained = torch.load(runs[0] / "learners.pt", weights_only=True)["actors"]
    assert trained.shape == start.shape  # [2, D, D, the entity layout's row]
    deliveries = pd.read_parquet(runs[0] / "deliveries.parquet")
    policy = deliveries[deliveries["kind"] == "policy"]
    n_params = sc.learner.actor.entity_params(2)
    payload = sc.network.channel.bits_per_slot - sc.network.encoding.header_bits
    assert set(policy["count"]) == {math.ceil(32 * n_params / payload)}
