"""The render-mode contract every course environment shares (`rlcourse.envs._render`):
the constructor refuses a mode it does not list, naming the ones it does, and render()
without a mode warns as Gymnasium's toy-text environments do and returns None."""

import gymnasium as gym
import pytest

import rlcourse.envs
from rlcourse.envs._render import checked_render_mode

IDS = sorted(rlcourse.envs.ENVIRONMENTS)


@pytest.mark.parametrize("env_id", IDS)
def test_an_unlisted_render_mode_is_refused_naming_the_listed_ones(env_id):
    env_class = type(gym.make(env_id).unwrapped)    # gym.make would wrap "human" itself
    modes = env_class.metadata["render_modes"]
    with pytest.raises(ValueError, match="render_mode must be None or one of") as refused:
        env_class(render_mode="video")
    assert "'video'" in str(refused.value)
    assert all(repr(mode) in str(refused.value) for mode in modes)


@pytest.mark.parametrize("env_id", IDS)
def test_render_without_a_render_mode_warns_and_returns_none(env_id, monkeypatch):
    warned = []
    monkeypatch.setattr(gym.logger, "warn", lambda message, *a, **k: warned.append(message))
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    assert env.render() is None
    assert len(warned) == 1 and "without a render_mode" in warned[0]
    assert all(repr(mode) in warned[0] for mode in env.metadata["render_modes"])


@pytest.mark.parametrize("env_id", IDS)
def test_every_listed_render_mode_renders(env_id):
    for mode in gym.make(env_id).unwrapped.metadata["render_modes"]:
        env = gym.make(env_id, render_mode=mode)
        env.reset(seed=0)
        assert env.render() is not None, mode


def test_checked_render_mode_passes_none_and_listed_modes():
    metadata = {"render_modes": ["ansi"]}
    assert checked_render_mode(None, metadata) is None
    assert checked_render_mode("ansi", metadata) == "ansi"
    with pytest.raises(ValueError, match="use 'ansi'"):
        checked_render_mode("rgb_array", metadata)
