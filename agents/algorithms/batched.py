"""The rollout-based algorithms: `hybrid` (eq. 21 batched) and `ppo` (PPO-clip).

One update = one rollout of n_steps x num_envs transitions collected with theta_old, then
n_epochs passes of shuffled minibatches. The only difference between the two is the
policy objective (see agents/objectives.py) and, for the hybrid, the choice of critic and
multiplier:

    critic 'v': V(s) by GAE targets;      q_hat = GAE return (A + V)
    critic 'q': q(s,a) by SARSA TD(0);    q_hat = q_w(s,a),  V(s) = E_pi q_w(s,.)
    multiplier 'q': q_hat (eq. 21)   'q-v': q_hat - V   'normalized': (q_hat - V) standardised
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..buffers import explained_variance, gae, minibatches, td0_targets
from ..config import BatchedConfig, HybridConfig, PPOConfig
from ..objectives import hybrid_loss, ppo_clip_loss, ratio_diagnostics
from ..policies import QCritic, ValueCritic
from .base import Agent, schedule


class BatchedAgent(Agent):
    cfg: BatchedConfig

    def __init__(self, cfg: BatchedConfig, observation_space, action_space):
        super().__init__(cfg, observation_space, action_space)
        self.rollout_len = cfg.n_steps
        self.critic_kind = getattr(cfg, "critic", "v")
        if self.critic_kind == "q":
            self.critic: nn.Module = QCritic(self.obs_dim, action_space, cfg.hidden_sizes, cfg.activation, cfg.ortho_init)
        else:
            self.critic = ValueCritic(self.obs_dim, cfg.hidden_sizes, cfg.activation, cfg.ortho_init)
        self.params = list(self.actor.parameters()) + list(self.critic.parameters())
        self.optimizer = torch.optim.Adam(self.params, lr=cfg.lr, eps=cfg.adam_eps, foreach=True)
        self.lr_schedule = schedule(cfg.lr_schedule, cfg.lr)
        self.clip_schedule = schedule(cfg.clip_schedule, cfg.clip_eps)

    def _modules(self):
        return {"actor": self.actor, "critic": self.critic, "optimizer": self.optimizer}

    # ----- targets ------------------------------------------------------------------
    @torch.no_grad()
    def _targets(self, rollout, obs_n, next_obs_n, rewards):
        """Returns per-sample (critic target, multiplier before normalisation, critic
        prediction at collection) as flat arrays."""
        T, N = rewards.shape
        cfg = self.cfg
        o = torch.from_numpy(obs_n.reshape(T * N, -1))
        no = torch.from_numpy(next_obs_n.reshape(T * N, -1))
        if self.critic_kind == "v":
            values = self.critic(o).numpy().reshape(T, N)
            next_values = self.critic(no).numpy().reshape(T, N)
            adv, returns = gae(rewards, values, next_values, rollout.terminated.astype(np.float32), rollout.dones.astype(np.float32), cfg.gamma, cfg.gae_lambda)
            q_hat, baseline, pred = returns, values, values
        else:
            acts = torch.from_numpy(rollout.actions.reshape(T * N, *rollout.actions.shape[2:]))
            env_acts = self.to_env_torch(acts)
            q_sa = self.critic(o, env_acts).numpy().reshape(T, N)
            # SARSA: a_{t+1} is the action the rollout took next; where the episode ended
            # (a truncation still bootstraps) or the rollout ends, a' ~ pi(.|s_{t+1}).
            next_act = self.actor.dist(no).sample().reshape(T, N, *rollout.actions.shape[2:])
            cont = torch.from_numpy(~rollout.dones[:-1])
            next_act[:-1][cont] = torch.from_numpy(rollout.actions[1:])[cont].to(next_act.dtype)
            next_q = self.critic(no, self.to_env_torch(next_act.reshape(T * N, *rollout.actions.shape[2:]))).numpy().reshape(T, N)
            returns = td0_targets(rewards, next_q, rollout.terminated.astype(np.float32), cfg.gamma)
            baseline = self.critic.expected(o, self.actor, self.to_env_torch).numpy().reshape(T, N)
            q_hat, pred = q_sa, q_sa
        if self.algo == "ppo":
            mult = q_hat - baseline
        else:
            mult = q_hat if cfg.multiplier == "q" else q_hat - baseline
        return returns.reshape(-1), mult.reshape(-1).astype(np.float32), pred.reshape(-1)

    # ----- one update ---------------------------------------------------------------
    def learn(self, rollout, progress_remaining: float) -> dict[str, float]:
        cfg = self.cfg
        obs_n = rollout.extras["obs_n"]
        next_obs_n = self.normalized_next_obs(rollout, obs_n)
        rewards = self.scale_rewards(rollout)
        returns, mult, pred = self._targets(rollout, obs_n, next_obs_n, rewards)
        T, N = rewards.shape
        batch = {
            "obs": torch.from_numpy(obs_n.reshape(T * N, -1)),
            "actions": torch.from_numpy(rollout.actions.reshape(T * N, *rollout.actions.shape[2:])),
            "logp_old": torch.from_numpy(rollout.extras["logp"].reshape(-1)),
            "mult": torch.from_numpy(mult),
            "returns": torch.from_numpy(returns),
            "pred_old": torch.from_numpy(pred.astype(np.float32)),
        }
        lr = self.lr_schedule(progress_remaining)
        clip_eps = max(self.clip_schedule(progress_remaining), 1e-3)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        normalize = (self.algo == "ppo" and cfg.norm_adv) or (self.algo == "hybrid" and cfg.multiplier == "normalized")
        stats = {"policy_loss": [], "value_loss": [], "entropy": [], "approx_kl": [], "clipfrac": []}
        stop = False
        for _epoch in range(cfg.n_epochs):
            for mb in minibatches(batch, cfg.batch_size):
                d = self.actor.dist(mb["obs"])
                logp = d.log_prob(mb["actions"])
                m = mb["mult"]
                if normalize and len(m) > 1:
                    m = (m - m.mean()) / (m.std() + 1e-8)
                if self.algo == "ppo":
                    pg_loss = ppo_clip_loss(logp, mb["logp_old"], m, clip_eps)
                else:
                    pg_loss = hybrid_loss(logp, mb["logp_old"], m, clip_eps)
                entropy = d.entropy().mean()
                if self.critic_kind == "q":
                    acts = self.to_env_torch(mb["actions"])
                    v = self.critic(mb["obs"], acts)
                else:
                    v = self.critic(mb["obs"])
                if self.algo == "ppo" and cfg.clip_vloss:
                    v_clipped = mb["pred_old"] + torch.clamp(v - mb["pred_old"], -clip_eps, clip_eps)
                    v_loss = 0.5 * torch.max((v - mb["returns"]) ** 2, (v_clipped - mb["returns"]) ** 2).mean()
                else:
                    v_loss = 0.5 * ((v - mb["returns"]) ** 2).mean()
                loss = pg_loss - cfg.ent_coef * entropy + cfg.vf_coef * v_loss
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm > 0:
                    nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
                self.optimizer.step()
                kl, cf = ratio_diagnostics(logp.detach(), mb["logp_old"], clip_eps)
                for k, val in (("policy_loss", pg_loss.item()), ("value_loss", v_loss.item()), ("entropy", entropy.item()), ("approx_kl", kl), ("clipfrac", cf)):
                    stats[k].append(val)
                if cfg.target_kl > 0 and kl > 1.5 * cfg.target_kl:
                    stop = True
                    break
            if stop:
                break
        out = {k: float(np.mean(v)) for k, v in stats.items()}
        out["explained_variance"] = explained_variance(pred, returns)
        out["lr"] = lr
        out["clip_eps"] = clip_eps
        if not self.discrete:
            out["action_std"] = float(self.actor.log_std.detach().exp().mean())
        return out


class HybridAgent(BatchedAgent):
    algo = "hybrid"
    cfg: HybridConfig


class PPOAgent(BatchedAgent):
    algo = "ppo"
    cfg: PPOConfig
