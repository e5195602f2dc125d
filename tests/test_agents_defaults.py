"""The defaults where no preset exists: where each value comes from, presets that pin what they
rely on, the hybrid's collapse guard (skip_uninformative, explore_before_signal) on returns that are all equal, and its KL-adaptive step size (kl_lr_target)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.algorithms import make_agent
from agents.config import ALGORITHMS, PRESET_DIR, config_class, load_toml, make_config, resolve_config
from agents.defaults import resolve
from agents.rollout import VectorEnvCollector
from drivesim_cli import main

OPERATIONAL = {"torch_threads", "log_interval"}  # how fast a run goes, not what it does


class ConstantRewardEnv(gym.Env):
    """Every action gets reward -1 until the time limit: every return is equal, so an advantage
    is only the critic's noise (MountainCar-v0 or Acrobot-v1 before the goal is first reached)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(3)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.state = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return self.state, {}

    def step(self, action):
        self.state = np.clip(self.state + self.np_random.normal(0, 0.05, 2), -1, 1).astype(np.float32)
        return self.state, self.reward(), False, False, {}

    def reward(self) -> float:
        return -1.0


class NoisyRewardEnv(ConstantRewardEnv):
    """The same, with rewards that differ (advantages that carry a signal)."""

    def reward(self) -> float:
        return float(self.np_random.choice([-1.0, 1.0]))


gym.register("test/ConstantReward-v0", entry_point=ConstantRewardEnv, max_episode_steps=50)
gym.register("test/NoisyReward-v0", entry_point=NoisyRewardEnv, max_episode_steps=50)


def _algo_of(preset) -> str:
    return next(a for a in sorted(ALGORITHMS, key=len, reverse=True) if preset.stem.startswith(a + "-"))


def test_every_preset_pins_every_key_it_relies_on():
    """A preset names every config key but the operational ones, so no change of a default can reach it."""
    for path in sorted(PRESET_DIR.glob("*.toml")):
        algo = _algo_of(path)
        missing = {f.name for f in dataclasses.fields(config_class(algo))} - set(load_toml(path)) - OPERATIONAL
        assert not missing, f"preset {path.name} relies on the defaults of {sorted(missing)}: pin them in the file"


def test_each_value_says_where_it_came_from(tmp_path):
    cfg, source, origins = resolve("hybrid", "CartPole-v1", overrides={"lr": 0.002})
    assert source == "preset hybrid-CartPole-v1.toml + overrides"
    assert origins["lr"] == "override" and cfg.lr == 0.002
    assert origins["n_steps"] == "preset hybrid-CartPole-v1.toml" and cfg.n_steps == 32
    assert origins["torch_threads"] == "default"
    # presets switched off: the defaults, as an env without a preset gets them
    cfg, source, origins = resolve("hybrid", "CartPole-v1", use_preset=False)
    assert source == "defaults" and set(origins.values()) == {"default"} and cfg == make_config("hybrid")
    f = tmp_path / "c.toml"
    f.write_text("n_epochs = 3\n")
    cfg, source, origins = resolve("ppo", "CartPole-v1", f)
    assert origins["n_epochs"] == str(f) and origins["n_steps"] == "default" and cfg.n_epochs == 3
    assert resolve_config("ppo", "CartPole-v1", f)[0] == cfg


def test_show_config_prints_each_origin(capsys):
    code = main(["train", "--env", "Pendulum-v1", "--algo", "hybrid", "--steps", "10", "--out", "unused", "--show-config",
                 "--set", "lr=0.001"])
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("# hybrid on Pendulum-v1: defaults + overrides")
    assert "lr = 0.001  # override" in out and "normalize_reward = True  # default" in out


def _rollout(rewards, terminated):
    from agents.rollout import Rollout

    rewards = np.asarray(rewards, np.float32).reshape(-1, 1)
    z = np.zeros((len(rewards), 1, 2), np.float32)
    return Rollout(z, np.zeros((len(rewards), 1), np.int64), rewards, np.asarray(terminated, bool).reshape(-1, 1),
                   np.zeros_like(rewards, bool), z, z[0])


def test_collapse_guard_skips_the_policy_step_of_a_rollout_without_signal_only():
    space = ConstantRewardEnv.observation_space, ConstantRewardEnv.action_space
    for explore in (True, False):
        guarded = make_agent("hybrid", make_config("hybrid", {"explore_before_signal": explore}), *space)
        assert guarded.updates_policy(_rollout([-1, -1, -1], [0, 1, 0]))  # an episode ended: its length is a signal
        assert not guarded.updates_policy(_rollout([-1, -1, -1], [0, 0, 0]))  # equal rewards, time limits only
        assert guarded.updates_policy(_rollout([-1, 0.5, -1], [0, 0, 0]))  # rewards differ
    unguarded = make_agent("hybrid", make_config("hybrid", {"skip_uninformative": False}), *space)
    assert unguarded.updates_policy(_rollout([-1, -1, -1], [0, 0, 0]))
    assert make_agent("ppo", make_config("ppo"), *space).updates_policy(_rollout([-1, -1, -1], [0, 0, 0]))  # PPO's min restores


def test_before_the_first_signal_the_guard_lets_the_policy_explore():
    space = ConstantRewardEnv.observation_space, ConstantRewardEnv.action_space
    agent = make_agent("hybrid", make_config("hybrid"), *space)  # the defaults: explore_before_signal
    assert agent.updates_policy(_rollout([-1, -1, -1], [0, 0, 0])) and agent.updates_policy(_rollout([-1, -1], [0, 0]))
    assert agent.updates_policy(_rollout([-1, 0.5, -1], [0, 0, 0]))  # the first signal engages the guard
    assert not agent.updates_policy(_rollout([-1, -1, -1], [0, 0, 0]))
    from_start = make_agent("hybrid", make_config("hybrid", {"explore_before_signal": False}), *space)
    assert not from_start.updates_policy(_rollout([-1, -1, -1], [0, 0, 0]))


def test_a_resumed_agent_keeps_its_guard_engaged_and_other_states_are_unchanged():
    space = ConstantRewardEnv.observation_space, ConstantRewardEnv.action_space
    agent = make_agent("hybrid", make_config("hybrid"), *space)
    agent.updates_policy(_rollout([-1, 0.5], [0, 0]))
    state = agent.state_dict()
    assert state["signal_seen"] is True
    resumed = make_agent("hybrid", make_config("hybrid"), *space)
    resumed.load_state_dict(state)
    assert not resumed.updates_policy(_rollout([-1, -1], [0, 0]))
    fresh = make_agent("hybrid", make_config("hybrid"), *space)
    fresh.load_state_dict({k: v for k, v in state.items() if k != "signal_seen"})  # saved before the key existed
    assert fresh.updates_policy(_rollout([-1, -1], [0, 0]))
    # a run without the switch (every preset) saves exactly the state it saved before it existed
    off = make_agent("hybrid", make_config("hybrid", {"skip_uninformative": False}), *space)
    assert "signal_seen" not in off.state_dict()


def _policy_drift(env_id: str, guard: bool, updates: int = 4) -> tuple[float, float]:
    """(Mean KL(initial || final) of the policy, how far the critic moved) after `updates` updates on `env_id`, the critic
    pinned at its fixed point -1 / (1 - gamma) (with a little noise): what it converges to once
    every return has been -1 per step for a while."""
    cfg = make_config("hybrid", {"skip_uninformative": guard, "explore_before_signal": False, "normalize_reward": False, "num_envs": 4, "n_steps": 64,
                                 "batch_size": 64, "n_epochs": 4})
    torch.manual_seed(0)
    collector = VectorEnvCollector(env_id, {}, cfg.num_envs, seed=0)
    agent = make_agent("hybrid", cfg, collector.observation_space, collector.action_space)
    head = agent.critic.net[-1]  # the value head (a Linear)
    with torch.no_grad():
        head.weight.mul_(1e-3)
        head.bias.fill_(-1.0 / (1.0 - cfg.gamma))
    obs = torch.from_numpy(np.random.default_rng(0).uniform(-1, 1, (256, 2)).astype(np.float32))
    with torch.no_grad():
        before = agent.actor.dist(obs).log_probs_all
        critic_before = agent.critic(obs)
    for _ in range(updates):
        agent.learn(collector.collect(agent.act, cfg.n_steps), 1.0)
    collector.close()
    with torch.no_grad():
        after = agent.actor.dist(obs).log_probs_all
        critic_moved = float((agent.critic(obs) - critic_before).abs().max())
    return float((before.exp() * (before - after)).sum(-1).mean()), critic_moved


def test_collapse_guard_stops_noise_steps_when_every_return_is_equal():
    (unguarded, _), (guarded, critic_moved) = _policy_drift("test/ConstantReward-v0", False), _policy_drift("test/ConstantReward-v0", True)
    # standardised, the critic's noise moves the policy as a real signal would; guarded, the
    # policy stays exactly where it was while the critic goes on learning
    assert unguarded > 1e-4 and guarded == 0.0 and critic_moved > 0.0, (unguarded, guarded, critic_moved)


def test_collapse_guard_leaves_updates_with_a_signal_unchanged():
    assert _policy_drift("test/NoisyReward-v0", False) == _policy_drift("test/NoisyReward-v0", True)


def test_a_checkpoint_from_before_the_guard_and_the_kl_target_resumes_without_them():
    from agents.config import saved_config, to_dict

    saved = to_dict(make_config("hybrid"))
    del saved["skip_uninformative"], saved["explore_before_signal"], saved["kl_lr_target"]  # what a hybrid checkpoint saved before the keys existed holds
    assert saved_config("hybrid", saved).skip_uninformative is False
    assert saved_config("hybrid", saved).kl_lr_target == 0.0  # its lr as its schedule gave it
    assert saved_config("hybrid", saved).explore_before_signal is False  # the guard as it was, from the start
    assert saved_config("hybrid", {**saved, "skip_uninformative": True}).skip_uninformative is True
    assert saved_config("ppo", to_dict(make_config("ppo"))) == make_config("ppo")


def test_the_kl_adaptive_step_size_shrinks_after_an_overshoot_and_recovers_up_to_the_schedule():
    from agents.algorithms.batched import adapted_lr_scale

    assert adapted_lr_scale(1.0, 0.05, 0.01) == pytest.approx(1 / 1.5)  # KL above 2x the target: smaller steps
    assert adapted_lr_scale(0.5, 0.015, 0.01) == 0.5  # within [target/2, 2 target]: kept
    assert adapted_lr_scale(0.5, 0.001, 0.01) == pytest.approx(0.75)  # below half: larger steps
    assert adapted_lr_scale(0.9, 0.001, 0.01) == 1.0  # never above the schedule's own lr


def _learn_updates(cfg, updates: int, env_id: str = "CartPole-v1"):
    collector = VectorEnvCollector(env_id, {}, cfg.num_envs, seed=0)
    torch.manual_seed(0)
    agent = make_agent("hybrid", cfg, collector.observation_space, collector.action_space)
    logs = [agent.learn(collector.collect(agent.act, cfg.n_steps), 1.0) for _ in range(updates)]
    collector.close()
    return agent, logs


def test_with_a_kl_target_the_lr_follows_the_policy_step_and_a_resumed_run_keeps_its_scale():
    shape = {"num_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 4, "lr": 3e-3, "lr_schedule": "constant"}
    agent, logs = _learn_updates(make_config("hybrid", {**shape, "kl_lr_target": 1e-4}), 3)
    # each update's KL is far above a tiny target, so each later update runs at 1/1.5 of the one before
    assert all(log["approx_kl"] > 2e-4 for log in logs)
    assert [log["lr"] for log in logs] == pytest.approx([3e-3, 2e-3, 3e-3 / 1.5 ** 2])
    state = agent.state_dict()
    assert state["lr_scale"] == pytest.approx(1 / 1.5 ** 3)
    resumed = make_agent("hybrid", make_config("hybrid", {**shape, "kl_lr_target": 1e-4}), agent.observation_space, agent.action_space)
    resumed.load_state_dict(state)
    assert resumed.lr_scale == state["lr_scale"]
    # without it (every preset) the lr is the schedule's, and the checkpoint holds what it always held
    plain, logs = _learn_updates(make_config("hybrid", {**shape, "kl_lr_target": 0.0}), 2)
    assert [log["lr"] for log in logs] == [3e-3, 3e-3] and "lr_scale" not in plain.state_dict()


WHITE_NOISE = {"exploration": "gaussian", "log_std_init": 0.0, "sde_sample_freq": -1}  # the hybrid's defaults before gSDE


def test_the_hybrid_explores_with_gsde_on_continuous_actions_only():
    """Its exploration defaults (gSDE, log_std_init -1, W redrawn every 32 steps) reach a Box action
    space only: on a Discrete one a run is the same, bit for bit, as with the white-noise settings."""
    shape = {"num_envs": 2, "n_steps": 64, "batch_size": 64}
    gsde, _ = _learn_updates(make_config("hybrid", shape), 2)
    white, _ = _learn_updates(make_config("hybrid", shape | WHITE_NOISE), 2)
    assert all(torch.equal(p, q) for p, q in zip(gsde.actor.state_dict().values(), white.actor.state_dict().values()))

    agent, _ = _learn_updates(make_config("hybrid", shape), 1, "Pendulum-v1")
    assert agent.actor.gsde and tuple(agent.actor.log_std.shape) == (64, 1)
    assert float(agent.actor.log_std.detach().mean()) == pytest.approx(-1.0, abs=0.05)  # one update from its start
    obs = np.zeros((2, 3), np.float32)
    agent.act(obs, np.array([True, True]))  # an episode start draws W
    drawn = agent._noise.clone()
    for _ in range(31):  # W is held for 32 steps ...
        agent.act(obs, np.array([False, False]))
    assert torch.equal(agent._noise, drawn)
    agent.act(obs, np.array([False, False]))  # ... then redrawn
    assert not torch.equal(agent._noise[0], drawn[0]) and not torch.equal(agent._noise[1], drawn[1])
    held = agent._noise.clone()
    agent.act(obs, np.array([True, False]))  # an episode start redraws its env's W only
    assert not torch.equal(agent._noise[0], held[0]) and torch.equal(agent._noise[1], held[1])
