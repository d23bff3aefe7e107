"""The README's Python examples run as written (the one that needs
gymnasium-robotics where it is installed)."""

import importlib.util
import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_examples_run():
    namespace = {}
    found = blocks()
    assert len(found) == 3
    for code in found:
        if "gymnasium_robotics" in code and importlib.util.find_spec("gymnasium_robotics") is None:
            continue
        exec(compile(code, str(README), "exec"), namespace)
    assert namespace["r"].shape == (65536,)
    assert namespace["loop"], "the Gaussian process has a level set U = 0.5"


@pytest.mark.skipif(importlib.util.find_spec("gymnasium_robotics") is None, reason="needs gymnasium-robotics")
def test_the_pointmaze_example_steps():
    namespace = {}
    for code in blocks():
        exec(compile(code, str(README), "exec"), namespace)
    env = namespace["env"]
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert "shaping_reward" in info
