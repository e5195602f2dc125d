"""FlatAdam (agents/optim.py) gives torch's Adam and clip_grad_norm_ bit for bit, including
critic-only steps, a checkpoint round trip, and parameters of sizes off the vector width."""

from __future__ import annotations

import copy
import io

import pytest
import torch
from torch import nn

from agents.optim import FlatAdam


def nets(seed: int):
    torch.manual_seed(seed)
    actor = nn.Sequential(nn.Linear(19, 64), nn.Tanh(), nn.Linear(64, 3))
    actor.log_std = nn.Parameter(torch.randn(3))  # odd sizes: the scalar tails of the kernels
    critic = nn.Sequential(nn.Linear(19, 5), nn.Tanh(), nn.Linear(5, 1))
    return actor, critic


def loss_of(actor, critic, x):
    return (actor(x) * actor.log_std.exp()).pow(2).mean() + 3.0 * critic(x).pow(2).mean()


def reference_step(actor, critic, opt, x, update_actor, max_norm):
    params = list(actor.parameters()) + list(critic.parameters())
    opt.zero_grad(set_to_none=True)
    loss_of(actor, critic, x).backward()
    if not update_actor:
        for p in actor.parameters():
            p.grad = None
    nn.utils.clip_grad_norm_(params, max_norm)
    opt.step()


def flat_step(actor, critic, flat, x, update_actor, max_norm):
    segments = [0, 1] if update_actor else [1]
    flat.zero_grad()
    loss_of(actor, critic, x).backward()
    flat.clip_grad_norm_(max_norm, segments)
    flat.step(segments)


def state_bytes(actor, critic, opt) -> list[bytes]:
    out = [p.detach().contiguous().numpy().tobytes() for p in list(actor.parameters()) + list(critic.parameters())]
    for i, s in sorted(opt.state_dict()["state"].items()):
        out += [str(i).encode()] + [s[k].contiguous().numpy().tobytes() for k in ("step", "exp_avg", "exp_avg_sq")]
    return out


def make(seed):
    actor, critic = nets(seed)
    opt = torch.optim.Adam(list(actor.parameters()) + list(critic.parameters()), lr=3e-3, eps=1e-5, foreach=True)
    return actor, critic, opt


@pytest.mark.parametrize("max_norm", [0.05, 100.0])  # clipping active / inactive
def test_flat_adam_is_torch_adam_bit_for_bit(max_norm):
    a1, c1, o1 = make(0)
    a2, c2, o2 = make(0)
    flat = FlatAdam(o2, [list(a2.parameters()), list(c2.parameters())])
    g = torch.Generator().manual_seed(1)
    # critic-only steps first (the actor's state is created later), then mixed
    schedule = [False, False, True, True, False, True] + [True] * 20
    for update_actor in schedule:
        x = torch.randn(37, 19, generator=g)
        reference_step(a1, c1, o1, x, update_actor, max_norm)
        flat_step(a2, c2, flat, x, update_actor, max_norm)
        assert state_bytes(a1, c1, o1) == state_bytes(a2, c2, o2)


def test_flat_adam_resumes_from_a_checkpoint_bit_for_bit():
    a1, c1, o1 = make(2)
    flat1 = FlatAdam(o1, [list(a1.parameters()), list(c1.parameters())])
    g = torch.Generator().manual_seed(3)
    for _ in range(5):
        flat_step(a1, c1, flat1, torch.randn(16, 19, generator=g), True, 0.5)
    buf = io.BytesIO()
    torch.save({"actor": a1.state_dict(), "critic": c1.state_dict(), "opt": o1.state_dict()}, buf)
    buf.seek(0)
    saved = torch.load(buf)
    a2, c2, o2 = make(99)  # other weights, overwritten by the checkpoint
    flat2 = FlatAdam(o2, [list(a2.parameters()), list(c2.parameters())])
    a2.load_state_dict(saved["actor"])
    c2.load_state_dict(saved["critic"])
    o2.load_state_dict(copy.deepcopy(saved["opt"]))
    flat2.adopt_state()
    for _ in range(5):
        x = torch.randn(16, 19, generator=g)
        flat_step(a1, c1, flat1, x, True, 0.5)
        flat_step(a2, c2, flat2, x, True, 0.5)
        assert state_bytes(a1, c1, o1) == state_bytes(a2, c2, o2)


def test_flat_adam_refuses_what_it_does_not_implement():
    actor, critic = nets(0)
    params = list(actor.parameters()) + list(critic.parameters())
    with pytest.raises(ValueError, match="plain Adam"):
        FlatAdam(torch.optim.Adam(params, weight_decay=0.1), [list(actor.parameters()), list(critic.parameters())])
    with pytest.raises(ValueError, match="in order"):
        FlatAdam(torch.optim.Adam(params), [list(critic.parameters()), list(actor.parameters())])
