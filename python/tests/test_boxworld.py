"""The box world as a Gymnasium vector env, bit for bit the Rust batch."""

import frontier
import gymnasium as gym
import numpy as np
import pytest
from frontier.oracle import BumpSum, GaussianBump, GaussianProcess
from frontier.shaping import StateIntrinsic, VectorField

ENV_CHUNK = 1024


def fnv1a(words: np.ndarray) -> int:
    """FNV-1a over 32-bit words, as the Rust test's `fingerprint`."""
    h = 0xCBF29CE484222325
    for w in words.tolist():
        h = ((h ^ w) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def bits(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float32).reshape(-1).view(np.uint32)


def world(task: str, dynamics: str, time_embedding: str, n: int, seed: int) -> frontier.BoxWorld:
    if task == "pure_exploration":
        oracle = GaussianBump([0.5, 0.5], 0.12)
    else:
        oracle = BumpSum([GaussianBump(c, 0.08) for c in ([0.5, 0.5], [0.2, 0.8], [0.8, 0.2])])
    config = {"task": {"kind": task}, "dynamics": dynamics, "time_embedding": time_embedding}
    return frontier.BoxWorld(n, config=config, oracle=oracle, shaping=VectorField(), seed=seed)


def actions(n: int, step: int) -> np.ndarray:
    """The Rust test's action sequence, in float32 arithmetic as there."""
    k = np.arange(2 * n)
    x = ((k * 7 + step * 3) % 19).astype(np.float32)
    return (np.float32(0.1) * (x / np.float32(9.0) - np.float32(1.0))).reshape(n, 2)


def pinned_words(task: str, dynamics: str, time_embedding: str) -> np.ndarray:
    """The words of `pinned_words` in crates/boxworld/src/tests.rs, through the
    compiled module: every observation, final observation (the whole buffer, as
    the Rust test hashes it), reward, flag and finished episode's statistics."""
    n = 2 * ENV_CHUNK + 5
    native = world(task, dynamics, time_embedding, n, seed=5).native
    words = []
    for step in range(130):
        obs, rewards, _, _, terminated, truncated = native.step(actions(n, step))
        final = native.final_obs()
        words += [bits(obs), bits(final), bits(rewards), np.concatenate([terminated, truncated]).astype(np.uint32)]
        ended, base, shaped, length, unsafe, band, at_goal = native.episodes()
        stats = [bits(base[ended]), bits(shaped[ended]), length[ended], unsafe[ended], band[ended], at_goal[ended]]
        words.append(np.stack([np.asarray(c).astype(np.uint32) for c in stats], axis=1).reshape(-1))
    return np.concatenate(words)


@pytest.mark.parametrize(
    "task,dynamics,time_embedding,pinned",
    [
        ("pure_exploration", "simulator", "none", 0x62928919FC00C285),
        ("pure_exploration", "real", "none", 0x779506595584B93A),
        ("goal_directed", "simulator", "linear", 0x071EC0D9E3697E0F),
        ("goal_directed", "real", "linear", 0x1CB7F078A67CA301),
    ],
)
def test_trajectories_are_the_rust_batchs_bit_for_bit(task, dynamics, time_embedding, pinned):
    got = fnv1a(pinned_words(task, dynamics, time_embedding))
    assert got == pinned, f"{got:#018x} != {pinned:#018x}"


def test_a_batch_stepped_from_other_threads_is_the_same():
    """The module's thread pool has the thread that imported it as one of its
    threads; a batch stepped from other threads (outside the pool, two at once)
    follows the same trajectory bit for bit."""
    import threading

    got: dict[int, int] = {}

    def run(k: int) -> None:
        got[k] = fnv1a(pinned_words("pure_exploration", "simulator", "none"))

    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    run(2)
    for t in threads:
        t.join()
    assert got == {k: 0x62928919FC00C285 for k in range(3)}, {k: f"{h:#018x}" for k, h in got.items()}


def test_a_forked_child_steps_a_batch_its_parent_stepped():
    """A child forked after the parent's batches ran (multiprocessing's `fork`)
    steps on its one thread; a pool whose other threads it does not have would
    leave it waiting forever."""
    import os
    import time

    env = frontier.BoxWorld(4 * ENV_CHUNK, seed=0)
    env.reset()
    zeros = np.zeros((4 * ENV_CHUNK, 2), np.float32)
    env.step(zeros)
    twin = frontier.BoxWorld(4 * ENV_CHUNK, seed=0)
    twin.reset()
    twin.step(zeros)
    twin.step(zeros)
    expected = twin.native.positions()
    pid = os.fork()
    if pid == 0:
        env.step(zeros)
        os._exit(0 if np.array_equal(env.native.positions(), expected) else 1)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            assert os.waitstatus_to_exitcode(status) == 0, "the child's step differs from the parent's"
            return
        time.sleep(0.05)
    os.kill(pid, 9)
    os.waitpid(pid, 0)
    pytest.fail("the forked child did not finish its step in 30 s")


def test_the_vector_env_returns_what_the_batch_computed():
    n = 37
    env, twin = world("goal_directed", "real", "linear", n, 11), world("goal_directed", "real", "linear", n, 11)
    obs, info = env.reset()
    assert info == {} and isinstance(env, gym.vector.VectorEnv)
    np.testing.assert_array_equal(obs, twin.native.obs())
    for step in range(130):
        obs, rewards, terminated, truncated, infos = env.step(actions(n, step))
        t_obs, t_rewards, t_base, t_shaped, t_term, t_trunc = twin.native.step(actions(n, step))
        t_final = twin.native.final_obs()
        np.testing.assert_array_equal(obs, t_obs)
        np.testing.assert_array_equal(rewards, t_rewards)
        np.testing.assert_array_equal(infos["base_reward"], t_base)
        np.testing.assert_array_equal(infos["shaping_reward"], t_shaped)
        np.testing.assert_array_equal(terminated, t_term)
        np.testing.assert_array_equal(truncated, t_trunc)
        done = t_term | t_trunc
        assert ("final_obs" in infos) == bool(done.any())
        if done.any():
            np.testing.assert_array_equal(infos["_final_obs"], done)
            np.testing.assert_array_equal(infos["final_obs"][done], t_final[done])
            ended, base, shaped, length, *_ = twin.native.episodes()
            np.testing.assert_array_equal(infos["_episode"], ended)
            np.testing.assert_array_equal(infos["episode"]["l"][ended], length[ended])
            np.testing.assert_array_equal(infos["episode"]["r"][ended], (base + shaped)[ended])


def test_same_step_autoreset_at_the_horizon():
    env = frontier.BoxWorld(8, config={"horizon": 5}, seed=0)
    obs, _ = env.reset()
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    for t in range(5):
        obs, _, terminated, truncated, infos = env.step(np.full((8, 2), 0.05, np.float32))
    assert truncated.all() and not terminated.any()
    # The returned observations start the next episode, inside the start box.
    assert ((obs >= 0.05) & (obs <= 0.2)).all()
    # The final ones are five steps of +0.05 (with noise) from the starts.
    assert (infos["final_obs"] > 0.25).all()
    np.testing.assert_array_equal(infos["episode"]["l"], 5)


def test_a_seed_restarts_every_stream_and_no_seed_continues_them():
    env = frontier.BoxWorld(4, seed=3)
    first, _ = env.reset()
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first, again)
    other, _ = env.reset()
    assert not np.array_equal(first, other)
    np.testing.assert_array_equal(frontier.BoxWorld(4, seed=3).reset()[0], first)
    starts = np.full((4, 2), 0.3)
    obs, _ = env.reset(options={"positions": starts})
    np.testing.assert_array_equal(env.positions(), starts.astype(np.float32))


def test_spaces_follow_the_config():
    env = frontier.BoxWorld(
        3,
        config={"dim": 3, "rotation": "per_episode", "start_lo": [0.1] * 3, "start_hi": [0.2] * 3},
        shaping=VectorField(dim=3, w=(0, 1)),
        seed=0,
    )
    assert env.single_action_space.shape == (3,) and env.single_action_space.high[0] == np.float32(0.1)
    # The state and the three entries of the episode's rotation W.
    assert env.single_observation_space.shape == (6,)
    assert env.observation_space.shape == (3, 6)
    obs, _ = env.reset()
    assert obs.shape == (3, 6)


def test_the_defaults_serve_every_dimension():
    for d in (2, 3, 4):
        env = frontier.BoxWorld(2, config={"dim": d, "start_lo": [0.1] * d, "start_hi": [0.2] * d}, seed=0)
        obs, _ = env.reset()
        assert obs.shape == (2, d) and env.oracle.dim == d


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="horizon"):
        frontier.BoxWorld(2, config={"horizon": 0})
    with pytest.raises(ValueError, match="config: unknown field `horizn`"):
        frontier.BoxWorld(2, config={"horizn": 10})
    with pytest.raises(ValueError, match="num_envs"):
        frontier.BoxWorld(0)
    with pytest.raises(ValueError, match="tabulate a Gaussian process"):
        frontier.BoxWorld(2, oracle=GaussianProcess(np.full((4, 2), 0.5)), shaping=StateIntrinsic())
    env = frontier.BoxWorld(2, seed=0)
    env.reset()
    with pytest.raises(ValueError, match=r"actions: expected an array of shape \(N, 2\)"):
        env.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"actions: expected an array of shape \(2, 2\)"):
        env.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"actions\[1, 0\]: expected a finite number"):
        env.step([[0.0, 0.0], [np.nan, 0.0]])
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"start": 1})


def test_an_array_a_step_returned_is_never_changed_by_a_later_step():
    """Each step returns new arrays: whatever the caller keeps of an earlier step
    (the arrays, a view, a buffer) keeps its numbers."""
    env = frontier.BoxWorld(64, seed=3)
    env.reset(seed=3)
    actions = np.full((64, 2), 0.05, np.float32)
    kept = env.step(actions)
    copies = [np.copy(a) for a in kept[:4]]
    view = kept[0][:, 0]
    buffer = memoryview(kept[1])
    for _ in range(5):
        obs, *_ = env.step(actions)
        assert not np.shares_memory(obs, kept[0])
    for a, c in zip(kept[:4], copies):
        np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(view, copies[0][:, 0])
    np.testing.assert_array_equal(np.frombuffer(buffer, np.float32), copies[1])
