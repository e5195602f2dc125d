"""The online algorithms, one update per environment step (section 4.1 of the seed):
`ac` (vanilla actor-critic, eq. 16-17) and `hybrid-online` (eq. 21 with theta_old the
actor one update behind). Both use the SARSA action-value critic

    w <- w + beta * (r + gamma * q_w(s',a') - q_w(s,a)) * grad_w q_w(s,a),  a' ~ pi(.|s')

with q_w(s',a') = 0 only when s' is terminal (a time-limit truncation bootstraps), and a'
is the action actually taken next (SARSA): it is cached and returned by the next `act`.

`OnlineAgent.learn` is that step. Like the batched agents (agents/algorithms/batched.py)
it calls `multiplier`, `value_loss` and `policy_loss`; the two algorithms differ only in
`policy_loss`, as agents/objectives.py shows them:

    ACAgent              log pi(a|s) * q                        (eq. 16)
    HybridOnlineAgent    log clip(pi/pi_old, 1-eps, 1+eps) * q  (eq. 21), pi_old one update behind
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..buffers import explained_variance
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

    # ----- what the algorithms choose ---------------------------------------------------
    @torch.no_grad()
    def multiplier(self, obs: torch.Tensor, q_sa: torch.Tensor) -> torch.Tensor:
        """What multiplies the policy term: q_w(s,a) (eq. 16), or q_w(s,a) - E_pi q_w(s,.)
        with multiplier 'q-v'; from the critic before this step's update."""
        mult = q_sa.detach()
        if self.cfg.multiplier == "q-v":
            mult = mult - self.critic.expected(obs, self.actor, self.to_env_torch)
        return mult

    def policy_loss(self, obs: torch.Tensor, actions: torch.Tensor, multiplier: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        """(loss, diagnostics) of the actor; the two online algorithms differ only here."""
        raise NotImplementedError

    def value_loss(self, q_sa: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """The SARSA TD(0) loss of the action-value critic."""
        return 0.5 * ((target - q_sa) ** 2).mean()

    # ----- one update per env step --------------------------------------------------
    def learn(self, rollout, progress_remaining: float) -> dict[str, float]:
        cfg = self.cfg
        s = torch.from_numpy(rollout.extras["obs_n"][0])
        a = torch.from_numpy(rollout.actions[0])
        r = torch.from_numpy(self.scale_rewards(rollout)[0])
        term = torch.from_numpy(rollout.terminated[0].astype(np.float32))
        s_next = torch.from_numpy(self.obs_norm(rollout.next_obs[0]))
        a_next = self._draw_next_action(s_next, rollout.dones[0])
        n = len(s)
        # q(s,a) and q(s',a') in one forward pass; only q(s,a) is trained
        q_both = self.critic(torch.cat([s, s_next]), self.to_env_torch(torch.cat([a, a_next])))
        q_sa, q_next = q_both[:n], q_both[n:].detach()
        target = r + cfg.gamma * (1.0 - term) * q_next
        mult = self.multiplier(s, q_sa)
        critic_loss = self.value_loss(q_sa, target)
        pg_loss, diagnostics = self.policy_loss(s, a, mult)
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
        self._accumulate({"policy_loss": pg_loss.item(), "value_loss": critic_loss.item(), "q": q_sa.mean().item(), **diagnostics},
                         q_sa.detach(), target)
        return {}

    def _draw_next_action(self, s_next: torch.Tensor, dones: np.ndarray) -> torch.Tensor:
        """a' ~ pi(.|s'), with the env's current gSDE noise; `act` reuses it as the next
        action where the episode goes on (SARSA)."""
        a_next, _ = self.sample_actions(s_next)
        self._noise_age -= 1  # that draw was not an env step
        self._next_action = a_next.numpy()
        self._next_valid = ~dones
        return a_next

    def before_actor_step(self) -> None:
        pass

    # ----- metrics --------------------------------------------------------------------
    def _accumulate(self, scalars: dict[str, float], pred: torch.Tensor, target: torch.Tensor) -> None:
        acc = self._acc
        for k, v in scalars.items():
            acc.setdefault(k, []).append(v)
        acc.setdefault("_pred", []).extend(pred.numpy().tolist())
        acc.setdefault("_target", []).extend(target.numpy().tolist())

    def flush_metrics(self) -> dict[str, float]:
        """Averages of the per-step scalars since the last flush (the trainer calls it
        every log_interval steps: per-step logging would dominate the run time)."""
        acc, self._acc = self._acc, {}
        if not acc:
            return {}
        pred, target = np.array(acc.pop("_pred")), np.array(acc.pop("_target"))
        out = {k: float(np.mean(v)) for k, v in acc.items()}
        out["explained_variance"] = explained_variance(pred, target)
        return {**out, **self.exploration_metrics()}


class ACAgent(OnlineAgent):
    """Vanilla actor-critic: theta <- theta + alpha * grad log pi(a|s) * q_w(s,a)."""

    config_class = ACConfig

    def policy_loss(self, obs, actions, multiplier):
        logp = self.actor.dist(obs).log_prob(actions)
        return vanilla_ac_loss(logp, multiplier), {}


class HybridOnlineAgent(OnlineAgent):
    """theta <- theta + alpha * grad log clip(pi_theta/pi_theta_old) * q_w(s,a), where
    theta_old is the actor before its previous update (one update behind)."""

    config_class = HybridOnlineConfig
    cfg: HybridOnlineConfig

    def __init__(self, cfg, observation_space, action_space):
        super().__init__(cfg, observation_space, action_space)
        self.old_actor = Actor(self.obs_dim, action_space, cfg.hidden_sizes, cfg.activation, cfg.ortho_init, cfg.exploration, cfg.log_std_init)
        self.old_actor.load_state_dict(self.actor.state_dict())
        self.old_actor.requires_grad_(False)

    def _modules(self):
        return {**super()._modules(), "old_actor": self.old_actor}

    def policy_loss(self, obs, actions, multiplier):
        logp = self.actor.dist(obs).log_prob(actions)
        with torch.no_grad():
            logp_old = self.old_actor.dist(obs).log_prob(actions)
        kl, cf = ratio_diagnostics(logp.detach(), logp_old, self.cfg.clip_eps)
        return hybrid_loss(logp, logp_old, multiplier, self.cfg.clip_eps), {"approx_kl": kl, "clipfrac": cf}

    def before_actor_step(self) -> None:
        # theta_old <- theta_t just before theta_t -> theta_{t+1}: one update behind.
        with torch.no_grad():
            for p_old, p in zip(self.old_actor.parameters(), self.actor.parameters()):
                p_old.copy_(p)
