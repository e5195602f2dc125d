"""Adam and gradient-norm clipping over one flat buffer: the same numbers as
``torch.optim.Adam(foreach=True)`` and ``nn.utils.clip_grad_norm_``, in a handful of ops.

The driving preset's update is 40 gradient steps on 64x64 MLPs, and torch's Adam and clip
spend most of their ~0.6 ms a step in Python and in one small kernel per parameter tensor
per op (13 tensors x 10 ops). Here every parameter, its gradient and its two moments are
views into four flat buffers, one contiguous segment per module (actor, critic), so each
Adam op is one call over a segment. Adam's arithmetic is elementwise and applied in
torch's order with the same scalars, so the results are bit for bit torch's
(tests/test_agents_optim.py). The per-tensor norms of the clip stay per tensor (its total
norm is the norm of those norms, whose rounding a single flat norm would change).

The wrapped ``torch.optim.Adam`` stays the owner of the state for checkpoints: its
``state[p]`` entries are views into the flat buffers, created lazily at a segment's first
step as torch creates them, and ``adopt_state`` copies a loaded state back into them.
"""

from __future__ import annotations

import torch
from torch import nn


class FlatAdam:
    """`optimizer` (an Adam over `segments`' parameters, in that order, one param group,
    no weight decay, amsgrad or maximize) stepped over flat buffers."""

    def __init__(self, optimizer: torch.optim.Adam, segments: list[list[nn.Parameter]]):
        (group,) = optimizer.param_groups
        params = [p for seg in segments for p in seg]
        if [id(p) for p in group["params"]] != [id(p) for p in params]:
            raise ValueError("FlatAdam: the optimizer's parameters must be the segments' in order")
        if group["weight_decay"] != 0 or group["amsgrad"] or group["maximize"]:
            raise ValueError("FlatAdam supports plain Adam only (no weight decay, amsgrad or maximize)")
        self.optimizer = optimizer
        self.group = group
        self.params = params
        n = sum(p.numel() for p in params)
        dtype = params[0].dtype
        self.flat_param = torch.zeros(n, dtype=dtype)
        self.flat_grad = torch.zeros(n, dtype=dtype)
        self.flat_exp_avg = torch.zeros(n, dtype=dtype)
        self.flat_exp_avg_sq = torch.zeros(n, dtype=dtype)
        self.flat_step = torch.zeros(len(params), dtype=torch.float32)  # Adam's per-tensor step counts
        self.segments: list[dict] = []  # per segment: its slice of the flat buffers and of the params
        offset, index = 0, 0
        self._views: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]] = []
        for seg in segments:
            start, first = offset, index
            for p in seg:
                k = p.numel()
                views = tuple(buf[offset:offset + k].view_as(p) for buf in
                              (self.flat_param, self.flat_grad, self.flat_exp_avg, self.flat_exp_avg_sq))
                views[0].copy_(p.detach())
                p.data = views[0]  # the parameter now lives in the flat buffer
                self._views.append(views)
                offset, index = offset + k, index + 1
            self.segments.append({"sl": slice(start, offset), "params": slice(first, index)})
        self.grads = [v[1] for v in self._views]
        self._taken = [0] * len(self.segments)  # Adam steps per segment (as its step tensors count)
        self.zero_grad()

    # ----- gradients --------------------------------------------------------------------
    def zero_grad(self) -> None:
        """Zero the flat gradient; backward then accumulates into it in place (0 + g is g,
        bit for bit, but for -0.0, which Adam's arithmetic maps to the same state)."""
        self.flat_grad.zero_()
        for p, g in zip(self.params, self.grads):
            if p.grad is not g:
                p.grad = g

    def clip_grad_norm_(self, max_norm: float, segments: list[int]) -> None:
        """`nn.utils.clip_grad_norm_` over the parameters of `segments` (2-norm, foreach):
        per-tensor norms, the norm of their stack, then one scale of the segments' gradients."""
        grads = self.grads if len(segments) == len(self.segments) else [g for i in segments for g in self.grads[self.segments[i]["params"]]]
        total_norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
        clip_coef_clamped = torch.clamp(float(max_norm) / (total_norm + 1e-6), max=1.0)
        for sl in self._slices(segments):
            self.flat_grad[sl].mul_(clip_coef_clamped)

    def _slices(self, segments: list[int]) -> list[slice]:
        """The flat ranges of `segments`: one range for all of them (elementwise ops give the
        same numbers over one range or over its parts)."""
        if len(segments) == len(self.segments):
            return [slice(0, self.flat_grad.numel())]
        return [self.segments[i]["sl"] for i in segments]

    # ----- the step -----------------------------------------------------------------------
    def step(self, segments: list[int]) -> None:
        """One Adam step of the parameters of `segments` (the others keep their state, as
        torch's Adam leaves a parameter without a gradient)."""
        group = self.group
        lr, (beta1, beta2), eps = group["lr"], group["betas"], group["eps"]
        state = self.optimizer.state
        for i in segments:
            ps = self.segments[i]["params"]
            if not state.get(self.params[ps.start]):  # (.get: the defaultdict would add an entry)
                self._init_state(ps)
        for i in segments:
            self._taken[i] += 1
        if len(segments) == len(self.segments) and len(set(self._taken)) == 1:
            runs = [(slice(0, self.flat_grad.numel()), slice(0, len(self.params)))]  # all in step: one pass
        else:
            runs = [(self.segments[i]["sl"], self.segments[i]["params"]) for i in segments]
        for sl, ps in runs:
            steps = self.flat_step[ps]
            steps.add_(1.0)
            step = float(steps[0])  # every tensor of a run has taken the same steps
            grad, exp_avg, exp_avg_sq = self.flat_grad[sl], self.flat_exp_avg[sl], self.flat_exp_avg_sq[sl]
            exp_avg.lerp_(grad, 1 - beta1)
            exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            bias_correction1 = 1 - beta1 ** step
            bias_correction2 = 1 - beta2 ** step
            step_size = (lr / bias_correction1) * -1
            denom = exp_avg_sq.sqrt().div_(bias_correction2 ** 0.5).add_(eps)
            self.flat_param[sl].addcdiv_(exp_avg, denom, value=step_size)

    def _init_state(self, ps: slice) -> None:
        """A segment's first step: Adam's state entries, as torch makes them (step 0, zero
        moments), as views into the flat buffers."""
        for i in range(ps.start, ps.stop):
            _, _, exp_avg, exp_avg_sq = self._views[i]
            self.flat_step[i] = 0.0
            exp_avg.zero_()
            exp_avg_sq.zero_()
            self.optimizer.state[self.params[i]] = {"step": self.flat_step[i], "exp_avg": exp_avg, "exp_avg_sq": exp_avg_sq}

    def adopt_state(self) -> None:
        """After `optimizer.load_state_dict`: copy the loaded state into the flat buffers and
        point the optimizer's entries at them again. A segment whose tensors have not all
        taken the same number of steps cannot step as one: a clear error."""
        state = self.optimizer.state
        for seg in self.segments:
            ps = seg["params"]
            have = [bool(state.get(self.params[i])) for i in range(ps.start, ps.stop)]
            if not any(have):
                continue
            if not all(have) or len({float(state[self.params[i]]["step"]) for i in range(ps.start, ps.stop)}) != 1:
                raise ValueError("optimizer state: the parameters of one module have taken different numbers of steps")
            for i in range(ps.start, ps.stop):
                s = state[self.params[i]]
                _, _, exp_avg, exp_avg_sq = self._views[i]
                self.flat_step[i] = s["step"]
                exp_avg.copy_(s["exp_avg"])
                exp_avg_sq.copy_(s["exp_avg_sq"])
                state[self.params[i]] = {**s, "step": self.flat_step[i], "exp_avg": exp_avg, "exp_avg_sq": exp_avg_sq}
            self._taken[self.segments.index(seg)] = int(self.flat_step[ps.start])
