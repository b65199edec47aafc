"""The iCub (or iCub_SIM) at a real table, over YARP middleware.

- :mod:`aara.world.yarp.config`: the one configuration file a lab edits (ports, image
  size, speeds, the postures and hand states as joint vectors, perception's settings),
  and its check against a control board's limits;
- :mod:`aara.world.yarp.board`, :mod:`aara.world.yarp.camera`: the ``right_arm`` control
  board through ``remote_controlboard``, and the right eye's port;
- :mod:`aara.world.yarp.embodiment`: :class:`~aara.world.yarp.embodiment.YarpTabletop`,
  the :class:`~aara.world.base.Embodiment` over them;
- :mod:`aara.world.yarp.check`: ``aara yarp check`` (connect, read, move nothing).

``yarp`` is an optional dependency, not on PyPI: importing this package (or
:mod:`aara.world`) does not import it; connecting does, and says what is missing when it
cannot. Any YARP build whose Python bindings ``import yarp`` finds will do.
"""

from __future__ import annotations

from aara.world.yarp.config import DEFAULT_CONFIG, ConfigError, YarpConfig, load_config

__all__ = ["DEFAULT_CONFIG", "ConfigError", "YarpConfig", "YarpTabletop", "load_config"]


def __getattr__(name: str):
    if name == "YarpTabletop":
        from aara.world.yarp.embodiment import YarpTabletop

        return YarpTabletop
    raise AttributeError(f"module 'aara.world.yarp' has no attribute {name!r}")
