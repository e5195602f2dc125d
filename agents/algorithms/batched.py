"""The rollout-based algorithms: `hybrid` (eq. 21 batched) and `ppo` (PPO-clip).

One update = one rollout of n_steps x num_envs transitions collected with theta_old, then
n_epochs passes of shuffled minibatches. `BatchedAgent.learn` is that loop; the two
algorithms differ only in the methods they override, as agents/objectives.py shows them:

    method                  HybridAgent                              PPOAgent
    multiplier              cfg.multiplier: q_hat, q_hat - V,        A = q_hat - V
                            or (q_hat - V) standardised per minibatch (standardised if norm_adv)
    policy_loss             log clip(rho) * m             (eq. 21)   min(rho A, clip(rho) A)  (eq. 20)
    value_loss              0.5 (pred - target)^2                    the same, or clipped around the
                                                                     rollout's prediction (clip_vloss)
    critic (cfg.critic)     'v' or 'q'                               'v'

    critic 'v': V(s) by GAE targets;      q_hat = GAE return (A + V)
    critic 'q': q(s,a) by SARSA TD(0);    q_hat = q_w(s,a),  V(s) = E_pi q_w(s,.)
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..buffers import explained_variance, gae, minibatches, td0_targets
from ..config import BatchedConfig, HybridConfig, PPOConfig
from ..objectives import hybrid_loss, ppo_clip_loss, ratio_diagnostic_tensors
from ..optim import FlatAdam
from ..policies import QCritic, ValueCritic
from .base import Agent, schedule

STAT_KEYS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac")


def adapted_lr_scale(scale: float, approx_kl: float, kl_target: float) -> float:
    """The KL-adaptive step size (as rl_games' 'adaptive' schedule): smaller after an update
    that moved the policy by more than twice the target, larger (never above 1) after one
    that moved it by less than half of it. Why: eq. 21 drops a sample once its ratio leaves
    the clip range, but nothing pulls it back (PPO's min does), so an overshooting update's
    damage stays; bounding the KL per update bounds it."""
    if approx_kl > 2.0 * kl_target:
        return scale / 1.5
    if approx_kl < 0.5 * kl_target:
        return min(1.0, scale * 1.5)
    return scale


class BatchedAgent(Agent):
    """The rollout/epochs/minibatches loop with a state-value critic and GAE. Subclasses
    give `multiplier`, `standardize_multiplier` and `policy_loss`, and may override
    `value_loss` and the critic (`make_critic`, `critic_targets`, `critic_prediction`)."""

    cfg: BatchedConfig

    def __init__(self, cfg: BatchedConfig, observation_space, action_space):
        super().__init__(cfg, observation_space, action_space)
        self.rollout_len = cfg.n_steps
        self.critic = self.make_critic()
        self.params = list(self.actor.parameters()) + list(self.critic.parameters())
        self.optimizer = torch.optim.Adam(self.params, lr=cfg.lr, eps=cfg.adam_eps, foreach=True)
        # torch's Adam and clip, bit for bit, over flat buffers: a few ops a step, not ~130
        self.flat_optimizer = FlatAdam(self.optimizer, [list(self.actor.parameters()), list(self.critic.parameters())])
        self.lr_schedule = schedule(cfg.lr_schedule, cfg.lr)
        self.clip_schedule = schedule(cfg.clip_schedule, cfg.clip_eps)
        self.updates_done = 0  # by this agent object: a resumed leg warms its critic up again
        self.lr_scale = 1.0  # kl_lr_target's controller: what the schedule's lr is multiplied by

    def _modules(self):
        return {"actor": self.actor, "critic": self.critic, "optimizer": self.optimizer}

    def state_dict(self):
        state = super().state_dict()
        if self.cfg.kl_lr_target > 0:  # (only then: a run without it saves what it always saved)
            state["lr_scale"] = self.lr_scale
        return state

    def load_state_dict(self, state) -> None:
        super().load_state_dict(state)
        self.flat_optimizer.adopt_state()  # the loaded moments into the flat buffers
        self.lr_scale = float(state.get("lr_scale", 1.0))

    # ----- what the algorithms choose ---------------------------------------------------
    def multiplier(self, q_hat: np.ndarray, baseline: np.ndarray) -> np.ndarray:
        """What multiplies the policy term, per sample, from the action value q_hat and
        the baseline V(s) (before any per-minibatch standardisation)."""
        raise NotImplementedError

    @property
    def standardize_multiplier(self) -> bool:
        """Standardise the multiplier per minibatch."""
        raise NotImplementedError

    def policy_loss(self, logp: torch.Tensor, logp_old: torch.Tensor, multiplier: torch.Tensor, clip_eps: float) -> torch.Tensor:
        raise NotImplementedError

    def updates_policy(self, rollout) -> bool:
        """Whether this rollout's minibatch steps update the actor (else only the critic)."""
        return True

    def value_loss(self, pred: torch.Tensor, target: torch.Tensor, pred_old: torch.Tensor, clip_eps: float) -> torch.Tensor:
        """The critic's regression loss; `pred_old` is its prediction at collection."""
        return 0.5 * ((pred - target) ** 2).mean()

    # ----- the critic: V(s) by GAE (the hybrid may choose q(s,a) instead) ---------------
    def make_critic(self) -> nn.Module:
        cfg = self.cfg
        return ValueCritic(self.obs_dim, cfg.hidden_sizes, cfg.activation, cfg.ortho_init)

    @torch.no_grad()
    def critic_targets(self, rollout, obs_n, next_obs_n, rewards):
        """(critic target, q_hat, baseline V(s), critic prediction at collection), each (T, N)."""
        T, N = rewards.shape
        values = self.critic(torch.from_numpy(obs_n.reshape(T * N, -1))).numpy().reshape(T, N)
        next_values = self.critic(torch.from_numpy(next_obs_n.reshape(T * N, -1))).numpy().reshape(T, N)
        _, returns = gae(rewards, values, next_values, rollout.terminated.astype(np.float32), rollout.dones.astype(np.float32),
                         self.cfg.gamma, self.cfg.gae_lambda)
        return returns, returns, values, values

    def critic_prediction(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.critic(obs)

    # ----- one update ---------------------------------------------------------------
    def learn(self, rollout, progress_remaining: float) -> dict[str, float]:
        cfg = self.cfg
        batch, returns, pred = self._rollout_batch(rollout)
        lr = self.lr_schedule(progress_remaining) * self.lr_scale
        clip_eps = max(self.clip_schedule(progress_remaining), 1e-3)
        self._update_policy = self.updates_policy(rollout) and self.updates_done >= cfg.critic_warmup
        self.updates_done += 1
        self._segments = [0, 1] if self._update_policy else [1]
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        stats: list[torch.Tensor] = []  # one row of STAT_KEYS per gradient step, read once at the end
        for _epoch in range(cfg.n_epochs):
            if not self._epoch(batch, clip_eps, stats):
                break
        columns = zip(*torch.stack(stats).tolist())
        out = {k: float(np.mean(v)) for k, v in zip(STAT_KEYS, columns)}
        out["explained_variance"] = explained_variance(pred, returns)
        out["multiplier_std"] = float(batch["mult"].std())  # before any per-minibatch standardisation
        out["lr"] = lr
        out["clip_eps"] = clip_eps
        if cfg.kl_lr_target > 0 and self._update_policy:
            self.lr_scale = adapted_lr_scale(self.lr_scale, out["approx_kl"], cfg.kl_lr_target)
        return {**out, **self.exploration_metrics()}

    def _rollout_batch(self, rollout):
        """The flat training batch of a rollout, with the critic's targets and predictions."""
        obs_n = rollout.extras["obs_n"]
        next_obs_n = self.normalized_next_obs(rollout, obs_n)
        rewards = self.scale_rewards(rollout)
        returns, q_hat, baseline, pred = self.critic_targets(rollout, obs_n, next_obs_n, rewards)
        returns, pred = returns.reshape(-1), pred.reshape(-1)
        mult = self.multiplier(q_hat, baseline).reshape(-1).astype(np.float32)
        T, N = rewards.shape
        batch = {
            "obs": torch.from_numpy(obs_n.reshape(T * N, -1)),
            "actions": torch.from_numpy(rollout.actions.reshape(T * N, *rollout.actions.shape[2:])),
            "logp_old": torch.from_numpy(rollout.extras["logp"].reshape(-1)),
            "mult": torch.from_numpy(mult),
            "returns": torch.from_numpy(returns),
            "pred_old": torch.from_numpy(pred.astype(np.float32)),
        }
        return batch, returns, pred

    def _epoch(self, batch: dict[str, torch.Tensor], clip_eps: float, stats: list[torch.Tensor]) -> bool:
        """One pass of minibatch steps over the rollout; False if approx KL stopped it early."""
        target_kl = self.cfg.target_kl
        for mb in minibatches(batch, self.cfg.batch_size):
            kl = self._minibatch_step(mb, clip_eps, stats)
            if target_kl > 0 and kl.item() > 1.5 * target_kl:
                return False
        return True

    def _minibatch_step(self, mb: dict[str, torch.Tensor], clip_eps: float, stats: list[torch.Tensor]) -> torch.Tensor:
        """One gradient step; appends its scalars (STAT_KEYS, a tensor) to `stats` and
        returns its approx KL (a 0-d tensor)."""
        cfg = self.cfg
        d = self.actor.dist(mb["obs"])
        logp = d.log_prob(mb["actions"])
        m = mb["mult"]
        if self.standardize_multiplier and len(m) > 1:
            m = (m - m.mean()) / (m.std() + 1e-8)
        pg_loss = self.policy_loss(logp, mb["logp_old"], m, clip_eps)
        with torch.set_grad_enabled(cfg.ent_coef != 0):  # without a bonus the entropy is only logged
            entropy = d.entropy().mean()
        v_loss = self.value_loss(self.critic_prediction(mb["obs"], mb["actions"]), mb["returns"], mb["pred_old"], clip_eps)
        # pg - 0 * entropy is pg exactly, and its gradient adds -0.0: the same numbers without it
        loss = (pg_loss - cfg.ent_coef * entropy if cfg.ent_coef != 0 else pg_loss) + cfg.vf_coef * v_loss
        self.flat_optimizer.zero_grad()
        loss.backward()
        # segment 0 is the actor, 1 the critic: a critic-only step leaves the actor's Adam
        # state as it is, and its gradient out of the clip's norm (as a None grad would)
        segments = self._segments
        if cfg.max_grad_norm > 0:
            self.flat_optimizer.clip_grad_norm_(cfg.max_grad_norm, segments)
        self.flat_optimizer.step(segments)
        kl, cf = ratio_diagnostic_tensors(logp.detach(), mb["logp_old"], clip_eps)
        stats.append(torch.stack([pg_loss.detach(), v_loss.detach(), entropy.detach(), kl, cf]))
        return kl


class HybridAgent(BatchedAgent):
    """eq. 21 batched: theta_old is the policy that collected the rollout; the critic is
    V(s) by GAE or, as in the paper, q(s,a) by SARSA TD(0)."""

    config_class = HybridConfig
    cfg: HybridConfig

    def __init__(self, cfg: HybridConfig, observation_space, action_space):
        super().__init__(cfg, observation_space, action_space)
        self.signal_seen = False  # a rollout with a signal has been learnt from: the collapse guard is engaged

    def multiplier(self, q_hat, baseline):
        return q_hat if self.cfg.multiplier == "q" else q_hat - baseline

    @property
    def standardize_multiplier(self) -> bool:
        return self.cfg.multiplier == "normalized"

    def policy_loss(self, logp, logp_old, multiplier, clip_eps):
        return hybrid_loss(logp, logp_old, multiplier, clip_eps)

    def updates_policy(self, rollout) -> bool:
        # The collapse guard. A rollout in which every reward is the same and no episode
        # terminated (only time limits) says nothing about which action is better: every return
        # is equal, and the advantages are only the critic's noise, which standardising blows up
        # to full-size steps. Eq. 21 has no term pulling the policy back (PPO's min has), so on
        # such rollouts the policy random-walks to low entropy. The critic still learns from them.
        # Before the run's first signal there is nothing learnt to lose, and that random walk is
        # the only exploration a sparse-reward env gets (explore_before_signal).
        if not self.cfg.skip_uninformative:
            return True
        informative = bool(rollout.terminated.any()) or float(np.ptp(rollout.rewards)) > 0.0
        self.signal_seen = self.signal_seen or informative
        return informative or (self.cfg.explore_before_signal and not self.signal_seen)

    def state_dict(self):
        state = super().state_dict()
        if self.cfg.skip_uninformative and self.cfg.explore_before_signal:  # a resumed run keeps its guard engaged
            state["signal_seen"] = self.signal_seen
        return state

    def load_state_dict(self, state) -> None:
        super().load_state_dict(state)
        self.signal_seen = bool(state.get("signal_seen", False))

    # ----- critic 'q': q_w(s,a) by SARSA TD(0) ----------------------------------------
    def make_critic(self) -> nn.Module:
        cfg = self.cfg
        if cfg.critic == "q":
            return QCritic(self.obs_dim, self.action_space, cfg.hidden_sizes, cfg.activation, cfg.ortho_init)
        return super().make_critic()

    @torch.no_grad()
    def critic_targets(self, rollout, obs_n, next_obs_n, rewards):
        if self.cfg.critic != "q":
            return super().critic_targets(rollout, obs_n, next_obs_n, rewards)
        T, N = rewards.shape
        action_shape = rollout.actions.shape[2:]
        o = torch.from_numpy(obs_n.reshape(T * N, -1))
        no = torch.from_numpy(next_obs_n.reshape(T * N, -1))
        acts = torch.from_numpy(rollout.actions.reshape(T * N, *action_shape))
        q_sa = self.critic(o, self.to_env_torch(acts)).numpy().reshape(T, N)
        # SARSA: a_{t+1} is the action the rollout took next; where the episode ended
        # (a truncation still bootstraps) or the rollout ends, a' ~ pi(.|s_{t+1}).
        next_act = self.actor.dist(no).sample().reshape(T, N, *action_shape)
        cont = torch.from_numpy(~rollout.dones[:-1])
        next_act[:-1][cont] = torch.from_numpy(rollout.actions[1:])[cont].to(next_act.dtype)
        next_q = self.critic(no, self.to_env_torch(next_act.reshape(T * N, *action_shape))).numpy().reshape(T, N)
        returns = td0_targets(rewards, next_q, rollout.terminated.astype(np.float32), self.cfg.gamma)
        baseline = self.critic.expected(o, self.actor, self.to_env_torch).numpy().reshape(T, N)
        return returns, q_sa, baseline, q_sa

    def critic_prediction(self, obs, actions):
        if self.cfg.critic == "q":
            return self.critic(obs, self.to_env_torch(actions))
        return super().critic_prediction(obs, actions)


class PPOAgent(BatchedAgent):
    """PPO-clip (eq. 20) on the GAE advantage, as CleanRL / SB3 implement it."""

    config_class = PPOConfig
    cfg: PPOConfig

    def multiplier(self, q_hat, baseline):
        return q_hat - baseline

    @property
    def standardize_multiplier(self) -> bool:
        return self.cfg.norm_adv

    def policy_loss(self, logp, logp_old, multiplier, clip_eps):
        return ppo_clip_loss(logp, logp_old, multiplier, clip_eps)

    def value_loss(self, pred, target, pred_old, clip_eps):
        if not self.cfg.clip_vloss:
            return super().value_loss(pred, target, pred_old, clip_eps)
        pred_clipped = pred_old + torch.clamp(pred - pred_old, -clip_eps, clip_eps)
        return 0.5 * torch.max((pred - target) ** 2, (pred_clipped - target) ** 2).mean()
