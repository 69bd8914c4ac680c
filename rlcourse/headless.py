"""Pick a rendering backend that works without a screen.

MuJoCo chooses its OpenGL backend from ``MUJOCO_GL`` when it is first imported. On a Linux
machine with no display (a server, CI, Colab) the default GLFW backend cannot open a window;
EGL (Mesa's software EGL is enough) renders off-screen. We set it only when no display is
available and the user has not chosen a backend, and only before MuJoCo is imported.
"""

import os
import platform
import sys

#: The values of ``MUJOCO_GL`` that Gymnasium's MuJoCo renderer takes (exactly these, in
#: lower case; gymnasium/envs/mujoco/mujoco_rendering.py), and what each one does.
MUJOCO_GL_BACKENDS = {
    "egl": "off-screen, no display needed",
    "osmesa": "off-screen in software, slower",
    "glfw": "a window on a display",
}
MUJOCO_GL_FIX = ("set MUJOCO_GL to one of " + ", ".join(
    f"{name} ({what})" for name, what in MUJOCO_GL_BACKENDS.items())
    + ", e.g. `export MUJOCO_GL=egl`, or unset it (`unset MUJOCO_GL`)")
# What `import mujoco` itself accepts (mujoco/rendering/classic/gl_context.py, lower-cased):
# any other value makes the import raise a RuntimeError that looks like a broken install.
_MUJOCO_IMPORTS_WITH = ("", "enable", "enabled", "on", "true", "1", "glfw",
                        "disable", "disabled", "off", "false", "0")
_MUJOCO_IMPORTS_WITH_ON = {"Linux": ("glx", "egl", "osmesa"), "Windows": ("wgl",),
                           "Darwin": ("cgl",)}


def mujoco_gl_problem(value: str | None = None) -> str | None:
    """What is wrong with ``MUJOCO_GL`` (`value`, default the environment's), or None.

    One line naming the variable, its value and the values it takes.
    """
    value = os.environ.get("MUJOCO_GL") if value is None else value
    if value is None or value in MUJOCO_GL_BACKENDS:
        return None
    return f"MUJOCO_GL={value!r} is not a rendering backend the course can use: {MUJOCO_GL_FIX}"


def mujoco_refuses_import(value: str | None = None) -> bool:
    """True when ``import mujoco`` raises because of ``MUJOCO_GL`` (`value`)."""
    value = os.environ.get("MUJOCO_GL") if value is None else value
    if value is None:
        return False
    allowed = (*_MUJOCO_IMPORTS_WITH, *_MUJOCO_IMPORTS_WITH_ON.get(platform.system(), ()))
    return value.lower().strip() not in allowed


def has_display() -> bool:
    """True when a window could be opened (an X11 or Wayland display, or not Linux)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def configure() -> str | None:
    """On a headless Linux machine, render off-screen; return MuJoCo's backend in force.

    Sets ``MUJOCO_GL=egl`` for MuJoCo (unless chosen already, or MuJoCo is imported) and
    ``SDL_VIDEODRIVER=offscreen`` for pygame, which Gymnasium's toy-text and classic-control
    environments use to draw ``rgb_array`` frames (without it SDL probes for a display and
    prints errors).
    """
    if not has_display():
        if "MUJOCO_GL" not in os.environ and "mujoco" not in sys.modules:
            os.environ["MUJOCO_GL"] = "egl"
            os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    return os.environ.get("MUJOCO_GL")
