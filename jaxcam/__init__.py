"""jaxcam: a vectorised JAX simulator and trainer for active-camera multi-object navigation.

``jaxcam.make("MultiON", ...)`` returns ``(env, params)`` in the gymnax 1.x style; the
kernels live in ``jaxcam.scenes``, ``jaxcam.geodesic``, ``jaxcam.sensors``,
``jaxcam.mapping`` and ``jaxcam.heuristic``.
"""

__version__ = "0.1.0"


def make(name: str = "MultiON", **options):
    """``(env, params)``: see ``jaxcam.registry.make``."""
    from jaxcam.registry import make as make_environment

    return make_environment(name, **options)
