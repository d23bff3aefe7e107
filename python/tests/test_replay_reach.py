"""`examples/python/replay_reach.py` on a hand-built run with a known answer."""

import importlib.util
import json
import pathlib
import struct

import numpy as np
import pytest

SCRIPT = pathlib.Path(__file__).resolve().parents[2] / "examples" / "python" / "replay_reach.py"
spec = importlib.util.spec_from_file_location("replay_reach", SCRIPT)
replay_reach = importlib.util.module_from_spec(spec)
spec.loader.exec_module(replay_reach)


def write_safetensors(path: pathlib.Path, tensors: dict) -> None:
    header, blobs, offset = {}, [], 0
    for name, array in tensors.items():
        blob = np.ascontiguousarray(array, dtype="<f4").tobytes()
        header[name] = {"dtype": "F32", "shape": list(array.shape), "data_offsets": [offset, offset + len(blob)]}
        blobs.append(blob)
        offset += len(blob)
    text = json.dumps(header).encode()
    path.write_bytes(struct.pack("<Q", len(text)) + text + b"".join(blobs))


def make_run(root: pathlib.Path, head: int = 20) -> pathlib.Path:
    """20 transitions of a 3-D run with one extra observation entry: the first
    half at the origin (far from the bump), then five 0.1 from its centre and
    five 0.3 from it; rewards 0 then 1."""
    run = root / "run"
    (run / "checkpoints" / "final").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"oracle": {"kind": "gaussian", "center": [0.5, 0.5, 0.5]}}))
    obs = np.zeros((20, 4), np.float32)
    obs[10:15, :3] = [0.6, 0.5, 0.5]
    obs[15:, :3] = [0.5, 0.5, 0.8]
    obs[:, 3] = 0.5  # not a state coordinate: never counted
    final = run / "checkpoints" / "final"
    meta = {"capacity": 100, "obs_dim": 4, "act_dim": 3, "len": 20, "head": head}
    (final / "replay.json").write_text(json.dumps(meta))
    rewards = np.repeat([0.0, 1.0], 10).astype(np.float32)
    write_safetensors(final / "replay.safetensors", {"obs": obs.reshape(-1), "rewards": rewards})
    return run


def test_the_share_near_the_bump_and_the_reward_by_part_of_training(tmp_path):
    near, rewards = replay_reach.reach(make_run(tmp_path), within=0.2, parts=4)
    np.testing.assert_array_equal(near, [0.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(rewards, [0.0, 0.0, 1.0, 1.0])
    near, _ = replay_reach.reach(tmp_path / "run", within=0.4, parts=2)
    np.testing.assert_array_equal(near, [0.0, 1.0])


def test_a_wrapped_buffer_and_a_bad_distance_are_refused(tmp_path, capsys):
    with pytest.raises(ValueError, match="wrapped round"):
        replay_reach.reach(make_run(tmp_path, head=5), within=0.2)
    with pytest.raises(SystemExit):
        replay_reach.main([str(tmp_path / "run"), "--within", "0"])
    assert "--within: expected a positive distance, got 0.0" in capsys.readouterr().err


def test_an_unfinished_run_is_named(tmp_path, capsys):
    run = tmp_path / "unfinished"
    run.mkdir()
    with pytest.raises(SystemExit):
        replay_reach.main([str(run)])
    assert f"{run}: no final checkpoint with a replay buffer" in capsys.readouterr().err
