"""A YARP control board reached through ``remote_controlboard``.

:class:`Board` and :class:`~aara.world.yarp.camera.Camera` are thin: they open the device
or the port, read and command, and turn every failed call into a :class:`YarpError` that
says what failed. They never retry. They import ``yarp`` only when made (:func:`yarp_module`), so
``aara.world`` imports without it; whichever ``yarp`` Python finds (a local build,
robotology-superbuild, conda-forge) is used.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import signal
import threading
import time
from collections.abc import Iterator
from types import ModuleType

import numpy as np

from aara.world.yarp.config import BoardLimits

#: The position-control mode's vocab, ``createVocab32('p', 'o', 's')``.
VOCAB_CM_POSITION = ord("p") | ord("o") << 8 | ord("s") << 16


class YarpError(RuntimeError):
    """YARP is missing, a device or port cannot be reached, or a call to it failed."""


_YARP: ModuleType | None = None


def yarp_module() -> ModuleType:
    """``import yarp`` and ``yarp.Network.init()``, once.

    Raises
    ------
    YarpError
        ``yarp`` cannot be imported, or no YARP name server answers.
    """
    global _YARP
    if _YARP is None:
        try:
            import yarp  # type: ignore[import-not-found]
        except ImportError as exc:
            raise YarpError(
                "the yarp world needs YARP's Python bindings ('import yarp' failed: "
                f"{exc}); install YARP (robotology-superbuild, conda-forge 'yarp', or "
                "build-yarp.sh) and put its site-packages on PYTHONPATH"
            ) from None
        yarp.Network.init()
        _YARP = yarp
    if not _YARP.Network.checkNetwork(2.0):
        raise YarpError(
            "no YARP name server answers (is yarpserver running, and does `yarp where` find it?)"
        )
    return _YARP


_opened = itertools.count(1)


@contextlib.contextmanager
def keep_sigchld() -> Iterator[None]:
    """Keep this process's SIGCHLD disposition across a YARP call that replaces it.

    Opening a ``remote_controlboard`` installs YARP's own SIGCHLD handler, which reaps
    every child of the process: ``subprocess`` then reads exit status 0 for children that
    failed. The disposition is put back afterwards (in the main thread only: Python sets
    signal handlers there alone).
    """
    main = threading.current_thread() is threading.main_thread()
    old = signal.getsignal(signal.SIGCHLD) if main else None
    try:
        yield
    finally:
        if main and old is not None:
            signal.signal(signal.SIGCHLD, old)


def local_name(prefix: str, what: str) -> str:
    """A new port name of this process: ``prefix/<pid>-<n>/what`` (two clients in one
    process never share one)."""
    return f"{prefix.rstrip('/')}/{os.getpid()}-{next(_opened)}/{what.lstrip('/')}"


class Board:
    """A control board (e.g. the iCub's ``/icub/right_arm``) through ``remote_controlboard``.

    Parameters
    ----------
    remote : str
        The board's port prefix.
    local : str
        This client's port prefix.
    timeout : float
        Seconds after which an encoder reading counts as stale (a lost connection).

    Raises
    ------
    YarpError
        The board cannot be reached or lacks an interface.
    """

    def __init__(self, remote: str, local: str, timeout: float = 0.5) -> None:
        yarp = yarp_module()
        self.remote = remote
        if not yarp.Network.queryName(f"{remote}/rpc:i").isValid():
            raise YarpError(f"no control board at {remote} (no port {remote}/rpc:i)")
        prop = yarp.Property()
        prop.put("device", "remote_controlboard")
        prop.put("remote", remote)
        prop.put("local", local)
        prop.put("timeout", float(timeout))
        self._driver = yarp.PolyDriver()
        with keep_sigchld():
            opened = self._driver.open(prop)
        if not opened or not self._driver.isValid():
            raise YarpError(f"cannot open the control board at {remote}")
        d = self._driver
        self._pos = d.viewIPositionControl()
        self._enc = d.viewIEncoders()
        self._lim = d.viewIControlLimits()
        self._mode = d.viewIControlMode()
        self._info = d.viewIAxisInfo()
        for name in ("_pos", "_enc", "_lim", "_mode"):
            if getattr(self, name) is None:
                self.close()
                raise YarpError(f"the board at {remote} lacks {name[1:]} control")
        self.axes = int(self._pos.getAxes())
        if self.axes < 1:
            self.close()
            raise YarpError(f"the board at {remote} reports no axes")
        self._yarp = yarp
        # the encoders stream in: wait for the first reading (a board that never sends
        # one is as good as absent)
        end = time.monotonic() + max(2.0, 4 * timeout)
        v = yarp.DVector(self.axes)
        while not self._enc.getEncoders(v):
            if time.monotonic() > end:
                self.close()
                raise YarpError(f"the control board at {remote} sends no encoder readings")
            time.sleep(0.01)

    # ------------------------------------------------------------------ reading
    def encoders(self) -> np.ndarray:
        """Every axis's encoder (degrees).

        Raises
        ------
        YarpError
            No fresh reading (the board's stream stopped: a lost connection).
        """
        v = self._yarp.DVector(self.axes)
        if not self._enc.getEncoders(v):
            raise YarpError(f"lost the connection to {self.remote}: no fresh encoder reading")
        return np.array(list(v), dtype=float)

    def limits(self) -> BoardLimits:
        """Each axis's position limits (degrees) and velocity limits (deg/s)."""
        pos, vel = [], []
        for axis in range(self.axes):
            lo, hi = self._yarp.DVector(1), self._yarp.DVector(1)
            if not self._lim.getLimits(axis, lo, hi):
                raise YarpError(f"{self.remote}: cannot read axis {axis}'s position limits")
            pos.append((float(lo[0]), float(hi[0])))
            vlo, vhi = self._yarp.DVector(1), self._yarp.DVector(1)
            if not self._lim.getVelLimits(axis, vlo, vhi):
                raise YarpError(f"{self.remote}: cannot read axis {axis}'s velocity limits")
            vel.append((float(vlo[0]), float(vhi[0])))
        return BoardLimits(position=pos, velocity=vel)

    def axis_names(self) -> list[str]:
        """The axes' names (``"?"`` where the board gives none)."""
        if self._info is None:
            return ["?"] * self.axes
        return [str(self._info.getAxisName(a)) or "?" for a in range(self.axes)]

    def ref_speeds(self) -> np.ndarray:
        """The position control's reference speeds (deg/s)."""
        v = self._yarp.DVector(self.axes)
        if not self._pos.getRefSpeeds(v):
            raise YarpError(f"lost the connection to {self.remote}: cannot read reference speeds")
        return np.array(list(v), dtype=float)

    def control_modes(self) -> list[int]:
        v = self._yarp.IVector(self.axes)
        if not self._mode.getControlModes(v):
            raise YarpError(f"lost the connection to {self.remote}: cannot read control modes")
        return list(v)

    # ------------------------------------------------------------------ commanding
    def prepare(self, axes: list[int], speeds: list[float]) -> None:
        """Put ``axes`` in position control at reference ``speeds`` (deg/s)."""
        y = self._yarp
        joints = y.IVector(axes)
        if not self._mode.setControlModes(
            len(axes), joints, y.IVector([VOCAB_CM_POSITION] * len(axes))
        ):
            raise YarpError(f"{self.remote}: cannot set position control")
        if not self._pos.setRefSpeeds(len(axes), joints, y.DVector([float(s) for s in speeds])):
            raise YarpError(f"{self.remote}: cannot set the reference speeds")

    def move(self, axes: list[int], targets: list[float]) -> None:
        """Position-control ``axes`` to ``targets`` (degrees), at the reference speeds."""
        y = self._yarp
        ok = self._pos.positionMove(
            len(axes), y.IVector(axes), y.DVector([float(t) for t in targets])
        )
        if not ok:
            raise YarpError(f"lost the connection to {self.remote}: a position command failed")

    def stop(self) -> bool:
        """Stop every axis where it is; False if the board did not answer."""
        try:
            return bool(self._pos.stop())
        except Exception:  # the device is gone: nothing more can be done from here
            return False

    def close(self) -> None:
        if self._driver is not None:
            self._driver.close()
            self._driver = None
