"""The benchmarks' adapter from a Stable-Baselines3 model to the policy interface of
:func:`agents.evaluate.evaluate`, so that SB3 (the anchor) is evaluated by the same code
as our agents."""


class SB3Policy:
    """agents.evaluate's policy interface over an SB3 model (deterministic actions)."""

    def __init__(self, model, env_id):
        self.model, self.env_id, self.env_kwargs = model, env_id, {}
        self.observation_space, self.action_space = model.observation_space, model.action_space

    def batch(self, obs):
        return self.model.predict(obs, deterministic=True)[0]
