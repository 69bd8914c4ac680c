"""Render episodes to small animations that show inline in a notebook.

Animations are GIFs embedded in the notebook (no ffmpeg needed), scaled down so that a
notebook stays under 1 MB. Rendering can differ between machines (OpenGL drivers), so mark
a cell that shows one with ``# NBVAL_IGNORE_OUTPUT``.
"""

import base64
import io

import numpy as np
from PIL import Image

from rlcourse import validate


def episode_frames(env, policy, seed=None, max_steps=1000):
    """Run one episode of `policy` (observation -> action) in `env` (render_mode "rgb_array").

    Returns ``(frames, total_reward, info)``: the frames as uint8 arrays, the first one
    after reset and one after each step, and the last step's info dictionary.
    """
    max_steps = validate.positive_int("max_steps", max_steps)
    if env.render_mode != "rgb_array":
        raise ValueError(f"make the environment with render_mode='rgb_array' (it has "
                         f"{env.render_mode!r}) so that its frames can be recorded")
    observation, info = env.reset(seed=seed)
    frames, total = [env.render()], 0.0
    for _ in range(max_steps):
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        total += float(reward)
        frames.append(env.render())
        if terminated or truncated:
            break
    return frames, total, info


def gif_bytes(frames, fps=10, width=240):
    """Encode `frames` (H x W x 3 uint8 arrays) as a looping GIF `width` pixels wide."""
    fps = validate.positive("fps", fps, fix="frames per second, e.g. 10")
    width = validate.positive_int("width", width, fix="the width in pixels, e.g. 240")
    if len(frames) == 0:
        raise ValueError("no frames to encode")
    images = []
    for frame in frames:
        image = Image.fromarray(np.asarray(frame, dtype=np.uint8))
        height = max(1, round(image.height * width / image.width))
        images.append(image.resize((width, height), Image.Resampling.LANCZOS)
                      .convert("P", palette=Image.Palette.ADAPTIVE, colors=128))
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                   duration=max(20, round(1000 / fps)), loop=0, optimize=True)
    return buffer.getvalue()


def animation(frames, fps=10, width=240):
    """An inline animation of `frames` for a notebook (an ``IPython.display.HTML``)."""
    from IPython.display import HTML

    data = base64.b64encode(gif_bytes(frames, fps, width)).decode("ascii")
    return HTML(f'<img src="data:image/gif;base64,{data}" width="{width}"/>')
