"""The Gymnasium wrappers on environments this package did not make."""

import frontier
import gymnasium as gym
import numpy as np
import pytest
from frontier.gym import StateIntrinsicShaping, VectorFieldShaping
from frontier.gym import vector as gv
from frontier.oracle import GaussianBump
from frontier.shaping import VectorField


class Point(gym.Env):
    """A point in the plane with a dict observation; the episode ends after
    `horizon` steps."""

    def __init__(self, horizon=7):
        self.observation_space = gym.spaces.Dict(
            {"observation": gym.spaces.Box(-np.inf, np.inf, (4,)), "goal": gym.spaces.Box(0, 1, (2,))}
        )
        self.action_space = gym.spaces.Box(-0.1, 0.1, (2,))
        self.horizon = horizon

    def _obs(self):
        return {"observation": np.concatenate([self.p, [0.0, 0.0]]).astype(np.float32), "goal": np.zeros(2, np.float32)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p, self.t = self.np_random.uniform(0.2, 0.4, 2), 0
        return self._obs(), {}

    def step(self, action):
        self.p = self.p + np.clip(action, -0.1, 0.1)
        self.t += 1
        return self._obs(), 1.0, False, self.t >= self.horizon, {}


BUMP = GaussianBump([0.5, 0.5], 0.12)


def position(obs):
    return obs["observation"][..., :2]


def test_the_wrapper_adds_the_vector_field_reward():
    env = VectorFieldShaping(Point(), BUMP, state_of=position, k_align=2.0)
    vf = VectorField(k_align=2.0)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(7):
        a = rng.uniform(-0.1, 0.1, 2)
        before = position(obs)
        obs, r, _, truncated, info = env.step(a)
        want = vf.reward(BUMP, before, position(obs))
        assert info["shaping_reward"] == pytest.approx(want, abs=1e-7)
        assert r == pytest.approx(1.0 + want, abs=1e-6) and info["base_reward"] == 1.0
    assert truncated
    replaced = StateIntrinsicShaping(Point(), BUMP, state_of=position, replace=True, scale=3.0)
    obs, _ = replaced.reset(seed=1)
    obs2, r, *_ = replaced.step(np.zeros(2))
    assert r == pytest.approx(3.0 * float(BUMP.value(position(obs2))), rel=1e-6)


@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.SAME_STEP, gym.vector.AutoresetMode.NEXT_STEP])
def test_the_vector_wrapper_shapes_every_transition_and_no_reset(mode):
    n = 3
    envs = gym.vector.SyncVectorEnv([lambda: Point(horizon=4)] * n, autoreset_mode=mode)
    wrapped = gv.VectorFieldShaping(envs, BUMP, state_of=position)
    twins = [Point(horizon=4) for _ in range(n)]
    obs, _ = wrapped.reset(seed=[10, 11, 12])
    states = [position(t.reset(seed=10 + i)[0]) for i, t in enumerate(twins)]
    vf = VectorField()
    rng = np.random.default_rng(5)
    pending_reset = np.zeros(n, bool)
    for _ in range(13):
        a = rng.uniform(-0.1, 0.1, (n, 2))
        obs, r, term, trunc, info = wrapped.step(a)
        for i, t in enumerate(twins):
            if pending_reset[i]:
                # A next-step reset: no transition, no shaping.
                assert info["shaping_reward"][i] == 0.0 and r[i] == 0.0
                states[i] = position(t.reset()[0])
                pending_reset[i] = False
                continue
            o, *_, tr, _ = t.step(a[i])
            want = vf.reward(BUMP, states[i], position(o))
            assert info["shaping_reward"][i] == pytest.approx(want, abs=1e-6)
            assert r[i] == pytest.approx(1.0 + want, abs=1e-6)
            states[i] = position(o)
            if tr:
                if mode == gym.vector.AutoresetMode.SAME_STEP:
                    states[i] = position(t.reset()[0])
                else:
                    pending_reset[i] = True
        np.testing.assert_allclose(position(obs), np.array(states), atol=1e-6)


def test_on_the_box_world_the_wrapper_is_the_worlds_own_reward():
    """A world without shaping, wrapped, earns what the world with it earns:
    including each transition into a same-step reset."""
    config = {"horizon": 9}
    plain = gv.VectorFieldShaping(
        frontier.BoxWorld(16, config=config, shaping=frontier.shaping.Shaping({"kind": "none"}, 2), seed=4),
        BUMP,
        k_align=1.25,
    )
    shaped = frontier.BoxWorld(16, config=config, shaping=VectorField(k_align=1.25), seed=4)
    plain.reset()
    shaped.reset()
    rng = np.random.default_rng(2)
    for _ in range(30):
        a = rng.uniform(-0.1, 0.1, (16, 2)).astype(np.float32)
        _, r_plain, *_ = plain.step(a)
        _, r_world, *_ = shaped.step(a)
        np.testing.assert_allclose(r_plain, r_world, rtol=1e-5, atol=1e-6)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="u_mid = 1.2 has no level set"):
        VectorFieldShaping(Point(), BUMP, state_of=position, u_mid=1.2)
    env = VectorFieldShaping(Point(), BUMP, state_of=lambda o: o["observation"])
    with pytest.raises(ValueError, match=r"state_of\(obs\): expected an array of shape \(2,\)"):
        env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        VectorFieldShaping(Point(), BUMP, state_of=position).step(np.zeros(2))
    with pytest.raises(TypeError, match="oracle"):
        VectorFieldShaping(Point(), "bump")
    envs = gym.vector.SyncVectorEnv([Point] * 2)
    with pytest.raises(ValueError, match=r"state_of\(obs\): expected states of shape \(2, 2\)"):
        gv.VectorFieldShaping(envs, BUMP, state_of=lambda o: o["observation"][:1, :2]).reset(seed=0)
