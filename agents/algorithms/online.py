"""The online algorithms, one update per environment step (section 4.1 of the seed):
`ac` (vanilla actor-critic, eq. 16-17) and `hybrid-online` (eq. 21 with theta_old the
actor one update behind). Both use the SARSA action-value critic

    w <- w + beta * (r + gamma * q_w(s',a') - q_w(s,a)) * grad_w q_w(s,a),  a' ~ pi(.|s')

with q_w(s',a') = 0 only when s' is terminal (a time-limit truncation bootstraps), and a'
is the action actually taken next (SARSA): it is cached and returned by the next `act`.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..config import ACConfig, HybridOnlineConfig
from ..objectives import hybrid_loss, ratio_diagnostics, vanilla_ac_loss
from ..policies import Actor, QCritic
from .base import Agent, schedule


class OnlineAgent(Agent):
    cfg: ACConfig
    rollout_len = 1

    def __init__(self, cfg: ACConfig, observation_space, action_space):
        super().__init__(cfg, observation_space, action_space)
        self.critic = QCritic(self.obs_dim, action_space, cfg.hidden_sizes, cfg.activation, cfg.ortho_init)
        # one Adam, two parameter groups (alpha for the actor, beta for the critic): half the
        # per-step optimiser overhead of two optimisers, same maths
        self.optimizer = torch.optim.Adam([{"params": list(self.actor.parameters()), "lr": cfg.lr_actor},
                                           {"params": list(self.critic.parameters()), "lr": cfg.lr_critic}], eps=cfg.adam_eps, foreach=True)
        self.lr_actor = schedule(cfg.lr_schedule, cfg.lr_actor)
        self.lr_critic = schedule(cfg.lr_schedule, cfg.lr_critic)
        self._next_action: np.ndarray | None = None  # a' sampled in the last update (SARSA)
        self._next_valid = np.zeros(cfg.num_envs, bool)
        self._acc: dict[str, list[float]] = {}

    def _modules(self):
        return {"actor": self.actor, "critic": self.critic, "optimizer": self.optimizer}

    def act(self, obs, episode_start):
        self.obs_norm.update(obs)
        obs_n = self.obs_norm(obs)
        self._refresh_noise(episode_start)
        keep = self._next_valid & ~episode_start if self._next_action is not None else np.zeros(len(obs), bool)
        if keep.all() and keep.size:  # every env continues: its action a' was drawn in the last update
            a = self._next_action.copy()
            self._noise_age += 1
        else:
            action, _ = self.sample_actions(torch.from_numpy(obs_n))
            a = action.numpy()
            if keep.any():
                a[keep] = self._next_action[keep]
        return a, self.to_env(a), {"obs_n": obs_n}

    def actor_loss(self, obs: torch.Tensor, actions: torch.Tensor, multiplier: torch.Tensor):
        """(loss, logp) for the actor; the subclasses differ only here."""
        raise NotImplementedError

    def learn(self, rollout, progress_remaining: float) -> dict[str, float]:
        cfg = self.cfg
        s = torch.from_numpy(rollout.extras["obs_n"][0])
        a = torch.from_numpy(rollout.actions[0])
        r = torch.from_numpy(self.scale_rewards(rollout)[0])
        term = torch.from_numpy(rollout.terminated[0].astype(np.float32))
        s_next = torch.from_numpy(self.obs_norm(rollout.next_obs[0]))
        # a' ~ pi(.|s'), with the env's current gSDE noise; reused as the next action.
        a_next, _ = self.sample_actions(s_next)
        self._noise_age -= 1  # that draw was not an env step
        self._next_action = a_next.numpy()
        self._next_valid = ~rollout.dones[0]
        n = len(s)
        # q(s,a) and q(s',a') in one forward pass; only q(s,a) is trained
        q_both = self.critic(torch.cat([s, s_next]), self.to_env_torch(torch.cat([a, a_next])))
        q_sa, q_next = q_both[:n], q_both[n:].detach()
        target = r + cfg.gamma * (1.0 - term) * q_next
        with torch.no_grad():  # the multiplier uses the critic before this step's update
            mult = q_sa.detach()
            if cfg.multiplier == "q-v":
                mult = mult - self.critic.expected(s, self.actor, self.to_env_torch)
        critic_loss = 0.5 * ((target - q_sa) ** 2).mean()
        pg_loss, logp, extra = self.actor_loss(s, a, mult)
        entropy = self.actor.dist(s).entropy().mean() if cfg.ent_coef else torch.zeros(())
        # Both steps from the same (s, a, r, s', a'), as section 4.1 computes both deltas
        # before applying them; the graphs are disjoint, so one backward serves both.
        self.optimizer.param_groups[0]["lr"] = self.lr_actor(progress_remaining)
        self.optimizer.param_groups[1]["lr"] = self.lr_critic(progress_remaining)
        self.optimizer.zero_grad(set_to_none=True)
        (critic_loss + pg_loss - cfg.ent_coef * entropy).backward()
        if cfg.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(self.critic.parameters(), cfg.max_grad_norm)
            nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.max_grad_norm)
        self.before_actor_step()
        self.optimizer.step()

        acc = self._acc
        for k, v in (("policy_loss", pg_loss.item()), ("value_loss", critic_loss.item()), ("q", q_sa.mean().item()), *extra.items()):
            acc.setdefault(k, []).append(v)
        acc.setdefault("_pred", []).extend(q_sa.detach().numpy().tolist())
        acc.setdefault("_target", []).extend(target.numpy().tolist())
        return {}

    def before_actor_step(self) -> None:
        pass

    def flush_metrics(self) -> dict[str, float]:
        """Averages of the per-step scalars since the last flush (the trainer calls it
        every log_interval steps: per-step logging would dominate the run time)."""
        acc, self._acc = self._acc, {}
        if not acc:
            return {}
        pred, target = np.array(acc.pop("_pred")), np.array(acc.pop("_target"))
        out = {k: float(np.mean(v)) for k, v in acc.items()}
        var = np.var(target)
        out["explained_variance"] = float("nan") if var == 0 else float(1 - np.var(target - pred) / var)
        if not self.discrete:
            out["action_std"] = float(self.actor.log_std.detach().exp().mean())
        return out


class ACAgent(OnlineAgent):
    """Vanilla actor-critic: theta <- theta + alpha * grad log pi(a|s) * q_w(s,a)."""

    algo = "ac"

    def actor_loss(self, obs, actions, multiplier):
        logp = self.actor.dist(obs).log_prob(actions)
        return vanilla_ac_loss(logp, multiplier), logp, {}


class HybridOnlineAgent(OnlineAgent):
    """theta <- theta + alpha * grad log clip(pi_theta/pi_theta_old) * q_w(s,a), where
    theta_old is the actor before its previous update (one update behind)."""

    algo = "hybrid-online"
    cfg: HybridOnlineConfig

    def __init__(self, cfg, observation_space, action_space):
        super().__init__(cfg, observation_space, action_space)
        self.old_actor = Actor(self.obs_dim, action_space, cfg.hidden_sizes, cfg.activation, cfg.ortho_init, cfg.exploration, cfg.log_std_init)
        self.old_actor.load_state_dict(self.actor.state_dict())
        self.old_actor.requires_grad_(False)

    def _modules(self):
        return {**super()._modules(), "old_actor": self.old_actor}

    def actor_loss(self, obs, actions, multiplier):
        logp = self.actor.dist(obs).log_prob(actions)
        with torch.no_grad():
            logp_old = self.old_actor.dist(obs).log_prob(actions)
        kl, cf = ratio_diagnostics(logp.detach(), logp_old, self.cfg.clip_eps)
        return hybrid_loss(logp, logp_old, multiplier, self.cfg.clip_eps), logp, {"approx_kl": kl, "clipfrac": cf}

    def before_actor_step(self) -> None:
        # theta_old <- theta_t just before theta_t -> theta_{t+1}: one update behind.
        with torch.no_grad():
            for p_old, p in zip(self.old_actor.parameters(), self.actor.parameters()):
                p_old.copy_(p)
