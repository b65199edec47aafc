"""A camera's port (e.g. the iCub's right eye, ``/icub/cam/right``), read frame by frame.

Like :class:`~aara.world.yarp.board.Board`, it never retries: a frame that does not come
is a :class:`~aara.world.yarp.board.YarpError`.
"""

from __future__ import annotations

import time

import numpy as np

from aara.world.yarp.board import YarpError, keep_sigchld, yarp_module


class Camera:
    """The latest frames of a camera's port (e.g. ``/icub/cam/right``).

    Parameters
    ----------
    remote : str
        The camera's output port.
    local : str
        This reader's port name.
    size : (int, int)
        The image size expected, (height, width); another is an error.

    Raises
    ------
    YarpError
        No such port, or it cannot be connected.
    """

    def __init__(self, remote: str, local: str, size: tuple[int, int]) -> None:
        yarp = yarp_module()
        self.remote, self.size = remote, size
        if not yarp.Network.queryName(remote).isValid():
            raise YarpError(f"no camera at {remote} (no such port)")
        self._yarp = yarp
        self._port = yarp.BufferedPortImageRgb()
        self._port.setStrict(False)
        with keep_sigchld():
            opened = self._port.open(local)
            connected = opened and yarp.Network.connect(remote, local, "tcp")
        if not opened:
            raise YarpError(f"cannot open the port {local}")
        self.local = local
        if not connected:
            self.close()
            raise YarpError(f"cannot connect {remote} to {local}")
        h, w = size
        self._buf = np.zeros((h, w, 3), dtype=np.uint8)
        self._img = yarp.ImageRgb()
        self._img.resize(w, h)
        self._img.setExternal(self._buf, w, h)
        #: When the last frame arrived (time.monotonic()), and its YARP time stamp.
        self.arrived: float | None = None
        self.stamp: float | None = None

    def poll(self) -> np.ndarray | None:
        """The newest frame that arrived since the last call (a copy), or None."""
        img = self._port.read(False)
        if img is None:
            return None
        h, w = self.size
        if img.width() != w or img.height() != h:
            raise YarpError(
                f"the camera at {self.remote} gives {img.width()}x{img.height()} frames; "
                f"the configuration says {w}x{h} ([camera] width, height)"
            )
        self._img.copy(img)
        try:
            env = self._yarp.Stamp()
            self.stamp = env.getTime() if self._port.getEnvelope(env) else None
        except (TypeError, AttributeError):  # bindings without envelopes: no stamp
            self.stamp = None
        self.arrived = time.monotonic()
        return self._buf.copy()

    def wait(self, timeout: float) -> np.ndarray:
        """The next frame, waiting at most ``timeout`` seconds.

        Raises
        ------
        YarpError
            No frame came in time (a missing frame).
        """
        end = time.monotonic() + timeout
        while True:
            frame = self.poll()
            if frame is not None:
                return frame
            if time.monotonic() >= end:
                raise YarpError(f"missing frame: none from {self.remote} for {timeout:g} s")
            time.sleep(0.002)

    def close(self) -> None:
        if self._port is not None:
            self._port.interrupt()
            self._port.close()
            self._port = None
