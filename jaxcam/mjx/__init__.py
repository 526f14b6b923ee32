"""The MuJoCo-MJX bridge (the ``mjx`` extra): scenes as MJCF and a physical embodiment.

- ``wall_boxes`` / ``scene_mjcf`` (``jaxcam.mjx.scene_export``): a ``Scene``'s wall cells merged into
  few boxes and written as MJCF with an episode's goals, for MuJoCo, MJX or a viewer. Plain NumPy:
  writing MJCF needs no MuJoCo.
- ``MjxEmbodiment`` (``jaxcam.mjx.embodiment``): a planar base with a panning camera, simulated by
  MJX, as the env's move step (``jaxcam.make("MultiON", embodiment="mjx")``).

``mujoco`` and ``mujoco-mjx`` are imported only when something needs them (``require``), so the
core never does; without the extra, ``require`` raises a one-line ``ValueError`` naming
``pip install jaxcam[mjx]`` (the CLIs print it and exit 2).
"""

from __future__ import annotations

from jaxcam.mjx.scene_export import ExportError, scene_mjcf, wall_boxes

MUJOCO_VERSION = "3.17.0"  # the version the extra pins (pyproject.toml): mujoco 4.x does not fit mjx 3.17
INSTALL_HINT = "pip install jaxcam[mjx]"


def require():
    """``(mujoco, mujoco.mjx)``, or a ValueError naming the extra to install."""
    try:
        import contextlib
        import io

        # mjx prints at import that its optional Warp backend is missing; jaxcam uses its JAX backend.
        with contextlib.redirect_stdout(io.StringIO()):
            import mujoco
            from mujoco import mjx
    except ImportError:
        raise ValueError(f"the MJX embodiment needs mujoco and mujoco-mjx {MUJOCO_VERSION}, which are not "
                         f"installed; run `{INSTALL_HINT}`") from None
    return mujoco, mjx


def __getattr__(name):
    if name == "MjxEmbodiment":
        from jaxcam.mjx.embodiment import MjxEmbodiment

        return MjxEmbodiment
    raise AttributeError(f"module 'jaxcam.mjx' has no attribute {name!r}")


__all__ = ["ExportError", "INSTALL_HINT", "MUJOCO_VERSION", "MjxEmbodiment", "require", "scene_mjcf", "wall_boxes"]
