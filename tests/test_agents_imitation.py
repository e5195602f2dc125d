"""agents/imitation.py (DAgger) and the critic warm-up: an actor fitted to an expert drives as
the expert does, on real tasks with fixed seeds; a warm-up leaves the actor untouched."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import agents
from agents.algorithms import make_agent
from agents.config import ConfigError, make_config
from agents.imitation import ImitationConfig, imitate
from agents.rollout import make_vector_env
from agents.train import RunState


def _cartpole_expert(obs, episode_start):
    # a hand-made balance law that holds CartPole for 500 steps on every seed tried
    return (10 * obs[:, 2] + obs[:, 3] > 0).astype(np.int64)


def _mountaincar_expert(obs, episode_start):
    # pump energy: push the way the car already moves
    return np.where(obs[:, 1:2] >= 0, 1.0, -1.0).astype(np.float32)


@pytest.mark.parametrize("env_id, algo, expert, threshold", [
    ("CartPole-v1", "hybrid", _cartpole_expert, 475.0),
    ("MountainCarContinuous-v0", "ppo", _mountaincar_expert, 80.0),
])
def test_dagger_student_drives_like_the_expert(env_id, algo, expert, threshold):
    torch.manual_seed(0)
    cfg = make_config(algo, {"num_envs": 4})
    envs = make_vector_env(env_id, None, 4)
    agent = make_agent(algo, cfg, envs.single_observation_space, envs.single_action_space)
    before = agents.evaluate(agents.DeterministicPolicy.from_agent(agent, env_id), episodes=5)
    rounds = imitate(agent, envs, expert, ImitationConfig(steps=8000, rounds=4, epochs=8, batch_size=256), seed=0)
    envs.close()
    after = agents.evaluate(agents.DeterministicPolicy.from_agent(agent, env_id), episodes=5)
    assert [r.beta for r in rounds] == [1.0, 0.5, 0.25, 0.125] and all(r.steps == 2000 for r in rounds)
    assert rounds[-1].fit_loss < rounds[0].new_state_loss  # the fit learnt the labels
    assert before.mean() < threshold <= after.mean(), (before, after)


def test_same_seed_same_student():
    def run():
        torch.manual_seed(0)
        cfg = make_config("hybrid", {"num_envs": 2})
        envs = make_vector_env("CartPole-v1", None, 2)
        agent = make_agent("hybrid", cfg, envs.single_observation_space, envs.single_action_space)
        imitate(agent, envs, _cartpole_expert, ImitationConfig(steps=1000, rounds=2, epochs=2, batch_size=128), seed=3)
        envs.close()
        return [p.detach().clone() for p in agent.actor.parameters()]

    assert all(torch.equal(a, b) for a, b in zip(run(), run()))


def test_an_expert_floor_keeps_the_expert_driving_its_share_of_every_round():
    """beta_min: the expert's share never falls below it; at 1 every round is the expert's own
    driving, so none of its episodes ends in the student's mistakes."""

    def run(beta_min):
        torch.manual_seed(0)
        cfg = make_config("hybrid", {"num_envs": 2})
        envs = make_vector_env("CartPole-v1", None, 2)
        agent = make_agent("hybrid", cfg, envs.single_observation_space, envs.single_action_space)
        rounds = imitate(agent, envs, _cartpole_expert, ImitationConfig(steps=2000, rounds=4, epochs=1, batch_size=128,
                                                                        beta_min=beta_min), seed=0)
        envs.close()
        return rounds

    assert [r.beta for r in run(0.3)] == [1.0, 0.5, 0.3, 0.3]
    floored, free = run(1.0), run(0.0)
    assert [r.beta for r in floored] == [1.0] * 4 and [r.beta for r in free] == [1.0, 0.5, 0.25, 0.125]
    # the expert balances the pole to the 500-step limit, so no episode of its driving ends with the pole down;
    # a student fitted for one epoch a round drops it
    assert all(r.terminated == 0 for r in floored) and any(r.terminated > 0 for r in free[1:])


@pytest.mark.parametrize("bad", [{"steps": 0}, {"rounds": -1}, {"beta_decay": 1.5}, {"beta_min": -0.1}, {"beta_min": 2},
                                 {"lr": 0.0}, {"batch_size": 2.5}])
def test_bad_imitation_settings_are_named(bad):
    name = next(iter(bad))
    with pytest.raises(ConfigError, match=name):
        ImitationConfig(**bad).validate()


@pytest.mark.parametrize("weights", [(), (1.0, -1.0), (0.0, 0.0), (float("nan"), 1.0), (True, 1.0)])
def test_bad_action_weights_are_named(weights):
    with pytest.raises(ConfigError, match="action_weights"):
        ImitationConfig(action_weights=weights).validate()


def _reference_expert(envs):
    import drivesim

    drivers = [drivesim.ReferenceDriver(e.unwrapped) for e in envs.envs]

    def expert(obs, episode_start):
        for i in np.flatnonzero(episode_start):
            drivers[i].reset()
        return np.stack([d() for d in drivers]).astype(np.float32)

    return expert


def test_action_weights_choose_which_actions_the_fit_follows():
    """Weight 0 on the throttle: the student learns to steer as the reference driver does, and
    its throttle is never fitted; weights of the wrong length are refused by name."""
    import drivesim  # noqa: F401  (registers the envs)

    def fit(weights):
        torch.manual_seed(0)
        cfg = make_config("ppo", {"num_envs": 2})
        envs = make_vector_env("drivesim/Track-v0", {"track": "oval"}, 2)
        agent = make_agent("ppo", cfg, envs.single_observation_space, envs.single_action_space)
        imitate(agent, envs, _reference_expert(envs), ImitationConfig(steps=3000, rounds=1, epochs=6, batch_size=256,
                                                                      action_weights=weights), seed=0)
        envs.close()
        return agent

    def errors(agent):  # per action, on the reference driver's own lap
        envs = make_vector_env("drivesim/Track-v0", {"track": "oval"}, 1)
        expert, (obs, _), out = _reference_expert(envs), envs.reset(seed=1), []
        start = np.ones(1, bool)
        for _ in range(400):
            label = expert(obs, start)
            out.append((agent.deterministic(obs) - label) ** 2)
            obs, *_ = envs.step(label)
            start[:] = False
        envs.close()
        return np.concatenate(out).mean(0)

    both, steer_only = errors(fit(None)), errors(fit((1.0, 0.0)))
    assert steer_only[0] < 0.05 and both[0] < 0.05  # both learnt to steer
    assert both[1] < 0.2 < steer_only[1]  # only the equally weighted fit learnt the throttle
    with pytest.raises(ConfigError, match="3 given, the action space has 2"):
        fit((1.0, 1.0, 1.0))


def test_the_clip_aware_loss_counts_only_a_shortfall_at_a_saturated_label():
    from agents.imitation import _policy_loss

    class Actor:  # a fixed mean, to read the loss off
        discrete = False

        def __init__(self, mean):
            self.mean = torch.tensor(mean)

        def dist(self, obs):
            return agents.policies.ActionDist(mean=self.mean, std=torch.ones_like(self.mean))

    bounds = (torch.tensor([-1.0, -1.0]), torch.tensor([1.0, 1.0]))
    label = torch.tensor([[1.0, -1.0]])  # full lock one way, full brake
    def loss(mean, target=label):
        return float(_policy_loss(Actor(mean), None, target, None, bounds))

    assert loss([[1.4, -2.0]]) == 0.0  # beyond both bounds: the env executes the labels
    assert loss([[0.9, -0.5]]) == pytest.approx(0.1 ** 2 + 0.5 ** 2)  # short of them: squared error
    # a label inside the bounds is plain squared error, even for a mean beyond a bound (it pulls it back)
    assert loss([[1.5, 0.0]], torch.tensor([[0.5, 0.2]])) == pytest.approx(1.0 + 0.04)
    assert float(_policy_loss(Actor([[1.4, -2.0]]), None, label)) == pytest.approx(0.16 + 1.0)  # off: plain


def test_clip_aware_fit_executes_the_saturated_labels_that_plain_squared_error_rounds_off():
    """MountainCarContinuous's bang-bang expert gives only labels of -1 and +1. Squared error on
    the mean fits a slope through the switch, where the executed push is weaker than the label;
    the clip-aware fit may overshoot the bound, and its executed action is the label more often."""

    def executed_error(clip_aware):
        torch.manual_seed(0)
        cfg = make_config("ppo", {"num_envs": 2})
        envs = make_vector_env("MountainCarContinuous-v0", None, 2)
        agent = make_agent("ppo", cfg, envs.single_observation_space, envs.single_action_space)
        imitate(agent, envs, _mountaincar_expert, ImitationConfig(steps=4000, rounds=2, epochs=4, batch_size=256,
                                                                  clip_aware=clip_aware), seed=0)
        obs, _ = envs.reset(seed=5)
        errors = []
        for _ in range(300):
            label = _mountaincar_expert(obs, None)
            errors.append(np.abs(agent.deterministic(obs) - label))  # deterministic() is what the env executes
            obs, *_ = envs.step(label)
        envs.close()
        return np.concatenate(errors).ravel()

    plain, clip_aware = executed_error(False), executed_error(True)
    assert clip_aware.mean() < 0.5 * plain.mean(), (plain.mean(), clip_aware.mean())
    assert np.mean(clip_aware < 1e-6) > np.mean(plain < 1e-6) + 0.2


def test_state_weights_choose_which_states_the_fit_follows():
    """``weigh``: MountainCarContinuous's expert pushes the way the car moves. Weight 0 on the
    states where it moves left: the student never learns to push left there, and pushes left
    no more than it did before the fit; all weights 1 fits both ways. A weigh that gives the wrong
    number of weights, or a negative one, is refused by name."""

    def fit(weigh):
        torch.manual_seed(0)
        cfg = make_config("ppo", {"num_envs": 2})
        envs = make_vector_env("MountainCarContinuous-v0", None, 2)
        agent = make_agent("ppo", cfg, envs.single_observation_space, envs.single_action_space)
        imitate(agent, envs, _mountaincar_expert, ImitationConfig(steps=4000, rounds=2, epochs=4, batch_size=256),
                seed=0, weigh=weigh)
        envs.close()
        return agent

    def pushes(agent):  # the student's mean push where the car moves left and where it moves right
        envs = make_vector_env("MountainCarContinuous-v0", None, 1)
        (obs, _), left, right = envs.reset(seed=5), [], []
        for _ in range(400):
            label = _mountaincar_expert(obs, None)
            (left if obs[0, 1] < 0 else right).append(float(agent.deterministic(obs)[0, 0]))
            obs, *_ = envs.step(label)
        envs.close()
        return np.mean(left), np.mean(right)

    alike = pushes(fit(lambda obs, start, info: np.ones(len(obs))))
    rightward_only = pushes(fit(lambda obs, start, info: (obs[:, 1] >= 0).astype(float)))
    assert alike[0] < -0.5 and alike[1] > 0.5, alike  # learnt both pushes
    assert rightward_only[1] > 0.5 and rightward_only[0] > alike[0] + 0.5, (alike, rightward_only)
    for bad, message in ((lambda obs, start, info: np.ones(3), "2 finite weights"),
                         (lambda obs, start, info: -np.ones(2), ">= 0")):
        with pytest.raises(ValueError, match=message):
            fit(bad)


def test_a_clip_aware_setting_that_is_not_a_bool_is_named():
    with pytest.raises(ConfigError, match="clip_aware"):
        ImitationConfig(clip_aware="yes").validate()


def test_critic_warmup_trains_the_critic_only_then_the_actor():
    torch.manual_seed(0)
    cfg = make_config("hybrid", {"num_envs": 2, "n_steps": 64, "batch_size": 64, "critic_warmup": 2, "lr_schedule": "constant"})
    envs = make_vector_env("CartPole-v1", None, 2)
    agent = make_agent("hybrid", cfg, envs.single_observation_space, envs.single_action_space)
    envs.close()
    state = RunState(seed=0, agent=agent.state_dict(), env_id="CartPole-v1", observation_space=agent.observation_space,
                     action_space=agent.action_space)
    actor0 = {k: v.clone() for k, v in agent.actor.state_dict().items()}
    critic0 = {k: v.clone() for k, v in agent.critic.state_dict().items()}

    def trained(steps):
        seen = {}

        def keep(ts):
            seen["agent"] = ts.agent

        agents.train("CartPole-v1", "hybrid", seed=0, steps=steps, config=cfg, progress=False, tensorboard=False,
                     resume_from=state, callback=keep, callback_every=steps)
        return seen["agent"]

    warm = trained(2 * 128)  # two updates: the warm-up
    assert all(torch.equal(actor0[k], v) for k, v in warm.actor.state_dict().items())
    assert not all(torch.equal(critic0[k], v) for k, v in warm.critic.state_dict().items())
    after = trained(3 * 128)  # the third update moves the actor
    assert not all(torch.equal(actor0[k], v) for k, v in after.actor.state_dict().items())
    with pytest.raises(ConfigError, match="critic_warmup"):
        make_config("hybrid", {"critic_warmup": -1})


def test_drivesim_train_imitate_fits_the_reference_driver_then_trains(tmp_path, capsys):
    """`drivesim train --imitate`: DAgger rounds logged, each fit learning the reference driver's
    labels, then RL from the fitted actor."""
    import csv

    from cli_run import TINY, run

    out = tmp_path / "run"
    code, _, err = run(capsys, "train", "--env", "drivesim/RandomTrack-v0", "--algo", "hybrid", "--steps", "128", "--out", str(out),
                       "--env-kwargs", '{"observe_grip": true, "max_steps": 300}', "--imitate", "4000", "--imitate-rounds", "2",
                       "--set", "critic_warmup=1", *TINY)
    assert code == 0, err
    rows = list(csv.DictReader((out / "imitation.csv").open()))
    assert [r["beta"] for r in rows] == ["1", "0.5"] and "imitation round 2/2" in err
    assert all(float(r["fit_loss"]) < float(r["new_state_loss"]) for r in rows)  # each fit learnt its labels
    assert all(0 < float(r["fit_seconds"]) < float(r["seconds"]) for r in rows)  # the fit is part of the round's time
    assert agents.load_checkpoint(out / "checkpoint.pt")["counters"]["steps"] == 128
    fitted = agents.load_checkpoint(out / "imitation.pt")  # the imitation's driver, before RL
    assert fitted["counters"]["imitation_steps"] == 4000 and fitted["env_kwargs"]["observe_grip"] is True
    assert "critic" not in fitted["agent"] and "critic" in agents.load_checkpoint(out / "checkpoint.pt")["agent"]
    assert (out / "imitation.pt").stat().st_size < 0.75 * (out / "checkpoint.pt").stat().st_size  # the actor's weights only
    code, _, err = run(capsys, "eval", "--checkpoint", str(out / "imitation.pt"), "--episodes", "1")
    assert code == 0, err
    # a run from it trains a fresh critic beside the fitted actor
    code, _, err = run(capsys, "train", "--env", "drivesim/RandomTrack-v0", "--algo", "hybrid", "--steps", "128",
                       "--out", str(tmp_path / "tuned"), "--env-kwargs", '{"observe_grip": true, "max_steps": 300}',
                       "--init-from", str(out / "imitation.pt"), "--set", "critic_warmup=1", *TINY)
    assert code == 0, err
    tuned = agents.load_checkpoint(tmp_path / "tuned" / "checkpoint.pt")["agent"]
    assert "critic" in tuned  # and the actor went on from the fitted one (a few updates away, not a fresh init)
    assert torch.allclose(tuned["actor"]["body.0.weight"], fitted["agent"]["actor"]["body.0.weight"], atol=0.02)


def test_drivesim_train_imitate_teacher_distils_checkpoints_into_one_student(tmp_path, capsys):
    """--imitate-teacher A,B: the labels are the checkpoints' mean action, so the student drives
    as their ensemble does; a teacher the run's env cannot feed is refused by name."""
    from cli_run import TINY, run

    def train(out, *extra, kwargs='{"track": "oval", "max_steps": 300}'):
        return run(capsys, "train", "--env", "drivesim/Track-v0", "--algo", "ppo", "--steps", "64", "--out", str(out),
                   "--env-kwargs", kwargs, "--imitate", "3000", "--imitate-rounds", "2", *extra, *TINY)

    teachers = []
    for seed in (0, 1):
        code, _, err = train(tmp_path / f"t{seed}", "--seed", str(seed))
        assert code == 0, err
        teachers.append(str(tmp_path / f"t{seed}" / "imitation.pt"))
    code, _, err = train(tmp_path / "student", "--seed", "5", "--imitate-teacher", ",".join(teachers))
    assert code == 0, err
    # the reference driver beside the teachers says where the hazards are: another fit, recorded
    code, _, err = train(tmp_path / "heavy", "--seed", "5", "--imitate-teacher", ",".join(teachers),
                         "--imitate-hazard-weight", "3", kwargs='{"track": "oval", "max_steps": 300, "obstacles": '
                         '[{"s": 60.0, "offset": 0.0, "length": 1.0, "width": 1.0}]}')
    assert code == 0, err
    heavy = agents.load_checkpoint(tmp_path / "heavy" / "imitation.pt")
    assert heavy["collector"]["imitation_hazard_weight"] == 3.0
    student = agents.load_policy(tmp_path / "student" / "imitation.pt")
    assert agents.load_checkpoint(tmp_path / "student" / "imitation.pt")["collector"]["imitation_teacher"] == ",".join(teachers)
    ensemble = [agents.load_policy(t) for t in teachers]
    env = gym.make("drivesim/Track-v0", track="oval")
    obs, _ = env.reset(seed=3)
    gap_to_ensemble, gap_between_teachers = [], []
    for _ in range(200):
        mean = np.mean([p(obs) for p in ensemble], axis=0)
        gap_to_ensemble.append(np.abs(student(obs) - mean).max())
        gap_between_teachers.append(np.abs(ensemble[0](obs) - ensemble[1](obs)).max())
        obs, _, term, trunc, _ = env.step(mean)
        if term or trunc:
            break
    assert np.mean(gap_to_ensemble) < 0.1 and np.mean(gap_to_ensemble) < np.mean(gap_between_teachers), \
        (np.mean(gap_to_ensemble), np.mean(gap_between_teachers))
    code, _, err = train(tmp_path / "bad1", "--imitate-teacher", str(tmp_path / "nothing.pt"))
    assert code == 2 and "--imitate-teacher" in err and "no such file" in err, err
    code, _, err = train(tmp_path / "bad2", "--imitate-teacher", teachers[0],
                         kwargs='{"track": "oval", "max_steps": 300, "observe_grip": true}')
    assert code == 2 and "--imitate-teacher" in err, err  # the teacher reads no grip: another observation
    code, _, err = train(tmp_path / "bad3", "--imitate-teacher", teachers[0],
                         kwargs='{"track": "oval", "max_steps": 300, "ray_layout": "forward"}')
    assert code == 2 and "trained with ray_layout='uniform'" in err, err


def test_imitate_keep_rounds_writes_each_round_and_a_shorter_budget_is_its_first_rounds(tmp_path, capsys):
    """--imitate-keep-rounds: imitation-round<K>.pt after every round; rounds 1-K of a run are a
    K-round run of the same steps per round, to the bit, so one run gives the budget curve."""
    from cli_run import TINY, run

    def train(out, steps, rounds, *extra):
        code, _, err = run(capsys, "train", "--env", "drivesim/Track-v0", "--algo", "ppo", "--steps", "64", "--out",
                           str(out), "--env-kwargs", '{"track": "oval", "max_steps": 300}', "--imitate", str(steps),
                           "--imitate-rounds", str(rounds), *extra, *TINY)
        assert code == 0, err

    train(tmp_path / "long", 3000, 3, "--imitate-keep-rounds")
    # labels with a wider gap to passed cars, passing boxes on the car's side, fitted clip-aware
    train(tmp_path / "wide", 2000, 2, "--imitate-margins", "1.5,2.4", "--imitate-box-side", "keep", "--imitate-clip-aware",
          "--imitate-pass-side", "left", "--imitate-box-line", "margin", "--imitate-pace", "0.8,0.6",
          "--imitate-pass-line", "tracking", "--imitate-car-braking", "held", "--imitate-epochs", "6", "--imitate-hazard-weight", "3", "--imitate-expert-floor", "0.6")
    collector = agents.load_checkpoint(tmp_path / "wide" / "imitation.pt")["collector"]
    assert collector["imitation_margins"] == [1.5, 2.4] and collector["imitation_box_side"] == "keep"
    assert collector["imitation_pass_side"] == "left" and collector["imitation_box_line"] == "margin"
    assert collector["imitation_pass_line"] == "tracking" and collector["imitation_car_braking"] == "held"
    assert collector["imitation_epochs"] == 6
    assert collector["imitation_pace"] == [0.8, 0.6] and collector["imitation_hazard_weight"] == 3.0
    assert collector["imitation_clip_aware"] is True and collector["imitation_expert_floor"] == 0.6
    assert (tmp_path / "wide" / "imitation.csv").read_text().splitlines()[2].startswith("1,0.6,")  # round 2: floored
    train(tmp_path / "short", 2000, 2)
    assert not {"imitation_clip_aware", "imitation_pace", "imitation_pass_side", "imitation_pass_line", "imitation_car_braking", "imitation_box_line", "imitation_epochs", "imitation_hazard_weight", "imitation_expert_floor"} & set(
        agents.load_checkpoint(tmp_path / "short" / "imitation.pt")["collector"])
    kept = sorted(p.name for p in (tmp_path / "long").glob("imitation-round*.pt"))
    assert kept == ["imitation-round1.pt", "imitation-round2.pt", "imitation-round3.pt"]
    assert not list((tmp_path / "short").glob("imitation-round*.pt"))  # off by default

    def weights(path):
        return agents.load_checkpoint(path)["agent"]["actor"]

    round2, short = weights(tmp_path / "long" / "imitation-round2.pt"), weights(tmp_path / "short" / "imitation.pt")
    assert all(torch.equal(round2[k], short[k]) for k in short)
    round3, final = weights(tmp_path / "long" / "imitation-round3.pt"), weights(tmp_path / "long" / "imitation.pt")
    assert all(torch.equal(round3[k], final[k]) for k in final)
    assert not all(torch.equal(round2[k], round3[k]) for k in final)
    assert agents.load_checkpoint(tmp_path / "long" / "imitation-round2.pt")["counters"]["imitation_steps"] == 2000


def test_imitate_epochs_sets_the_passes_of_the_fit(tmp_path, capsys):
    """--imitate-epochs N: more passes over the same labelled data fit it more closely."""
    from cli_run import TINY, run

    fit_loss = {}
    for epochs in ("1", "12"):
        out = tmp_path / f"e{epochs}"
        code, _, err = run(capsys, "train", "--env", "drivesim/Track-v0", "--algo", "ppo", "--steps", "64", "--out",
                           str(out), "--env-kwargs", '{"track": "oval", "max_steps": 300}', "--imitate", "1500",
                           "--imitate-rounds", "1", "--imitate-epochs", epochs, *TINY)
        assert code == 0, err
        fit_loss[epochs] = float((out / "imitation.csv").read_text().splitlines()[1].split(",")[6])
        assert agents.load_checkpoint(out / "imitation.pt")["collector"]["imitation_epochs"] == int(epochs)
    assert fit_loss["12"] < 0.8 * fit_loss["1"], fit_loss


@pytest.mark.parametrize("argv, message", [
    (["--env", "CartPole-v1", "--imitate", "100"], "single-car drivesim env"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "-5"], "--imitate must be >= 0"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-rounds", "0"], "--imitate-rounds"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-weights", "10,1"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-teacher", "pretrained"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-keep-rounds"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-clip-aware"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-margins", "1.5,2.4"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-margins", "1.5"], "BOX,CAR"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-margins", "1.5,-1"], "BOX,CAR"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-margins", "1.5,2",
      "--imitate-teacher", "pretrained"], "give one of them"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-box-side", "keep"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-hazard-weight", "3"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-hazard-weight", "0"], "one weight > 0"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-hazard-weight", "3,1"], "one weight > 0"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-hazard-weight", "heavy"], "expected a number"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-hazard-weight", "3", "--imitate-teacher",
      "pretrained", "--set", "vectorization=async"], "needs the sub-envs in this process"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-expert-floor", "0.25"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-expert-floor", "1.5"], "share of the steps in [0, 1]"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-expert-floor", "some"], "expected a share"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-pace", "0.8,0.6"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-pace", "0.8"], "CORNER,BRAKE"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-pace", "0.8,1.2"], "(0, 1]"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-pace", "0.8,0.6",
      "--imitate-teacher", "pretrained"], "--imitate-pace shapes"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-box-side", "keep",
      "--imitate-teacher", "pretrained"], "--imitate-box-side shapes"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-box-side", "nearest"], "invalid choice"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-pass-side", "left"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-pass-side", "left",
      "--imitate-teacher", "pretrained"], "--imitate-pass-side shapes"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-pass-side", "right"], "invalid choice"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-box-line", "margin"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-pass-line", "tracking"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-pass-line", "tracking",
      "--imitate-teacher", "pretrained"], "--imitate-pass-line shapes"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-pass-line", "now"], "invalid choice"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-car-braking", "held"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-car-braking", "held",
      "--imitate-teacher", "pretrained"], "--imitate-car-braking shapes"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-car-braking", "hard"], "invalid choice"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-epochs", "8"], "give --imitate STEPS"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate-pace", "0.8,0.6", "--imitate-epochs", "8"],
     "--imitate-pace, --imitate-epochs apply to --imitate's fit"),  # it names the flags given, only those
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-epochs", "0"], "--imitate-epochs > 0"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-box-line", "margin",
      "--imitate-teacher", "pretrained"], "--imitate-box-line shapes"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-weights", "10,x"], "numbers separated by commas"),
    (["--env", "drivesim/RandomTrack-v0", "--imitate", "100", "--imitate-weights", "0,0"], "not all 0"),
])
def test_drivesim_train_imitate_refuses_what_it_cannot_do(tmp_path, capsys, argv, message):
    from cli_run import run

    code, _, err = run(capsys, "train", "--algo", "hybrid", "--steps", "64", "--out", str(tmp_path / "x"), *argv)
    assert code == 2 and message in err, err


def test_imitation_in_worker_processes_fits_the_same_student(tmp_path, capsys):
    """`--set vectorization=async`: each sub-env runs in its own process and labels its own
    observations (drivesim.driver.ExpertLabels); the labels, so the student, are the ones the
    in-process expert gives."""
    from cli_run import TINY, run

    students = {}
    for kind in ("sync", "async"):
        out = tmp_path / kind
        code, _, err = run(capsys, "train", "--env", "drivesim/RandomTrack-v0", "--algo", "hybrid", "--steps", "64",
                           "--out", str(out), "--env-kwargs", '{"randomize": "full", "ray_hit_info": true, "max_steps": 200}',
                           "--imitate", "1200", "--imitate-rounds", "2", *TINY, "--set", f"vectorization={kind}")
        assert code == 0, err
        students[kind] = agents.load_checkpoint(out / "imitation.pt")["agent"]
    sync, async_ = students["sync"]["actor"], students["async"]["actor"]
    assert sync.keys() == async_.keys() and all(torch.equal(v, async_[k]) for k, v in sync.items())


def test_imitation_without_an_expert_needs_labelled_envs():
    envs = make_vector_env("CartPole-v1", None, 2, "sync")
    agent = make_agent("hybrid", make_config("hybrid", {"num_envs": 2}), envs.single_observation_space,
                       envs.single_action_space)
    with pytest.raises(ValueError, match="info\\['expert_action'\\]"):
        imitate(agent, envs, None, ImitationConfig(steps=100, rounds=1), seed=0)
    envs.close()
