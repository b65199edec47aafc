"""A private YARP network on loopback for the tests: a name server and YARP's fake devices.

Everything runs on 127.0.0.1 (``YARP_IP``), from a private ``HOME``/``YARP_CONF`` folder
whose ``yarp.conf`` (``yarp conf 127.0.0.1 <free port>``) points at a ``yarpserver
--read`` started here on a free port; the fake control board (``fakeMotionControl``
behind ``controlBoard_nws_yarp``) and the fake camera (``fakeFrameGrabber`` behind
``frameGrabber_nws_yarp``) are ``yarpdev`` processes started here too. Every process is
stopped at the end, also on failure (:meth:`YarpNetwork.close`).

:func:`yarp_missing` says why the YARP tests must skip: only when ``import yarp`` fails
(or YARP's programs are not on PATH beside it).
"""

from __future__ import annotations

import os
import random
import shutil
import socket
import subprocess
import time
from pathlib import Path

#: Position limits (degrees) of the fake right_arm board: the iCub's, roughly.
LIMITS_MIN = (-95.5, 0.0, -37.0, 15.5, -90.0, -90.0, -20.0, 0.0, 10.0, 0, 0, 0, 0, 0, 0, 0)
LIMITS_MAX = (8.0, 160.8, 80.0, 106.0, 90.0, 30.0, 40.0, 60.0, 90.0, 90, 180, 90, 180, 90, 180, 270)
#: fakeMotionControl's velocity limit on every axis (deg/s), which it does not take from
#: its configuration.
FAKE_VELOCITY_MAX = 50.0


def yarp_missing() -> str | None:
    """Why the YARP tests cannot run here (None: they can)."""
    try:
        import yarp  # noqa: F401
    except ImportError as exc:
        return f"needs YARP's Python bindings ('import yarp' failed: {exc})"
    for program in ("yarp", "yarpserver", "yarpdev"):
        if shutil.which(program) is None:
            return f"'import yarp' works but YARP's {program} is not on PATH"
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ephemeral_low() -> int:
    """The lowest port the kernel hands out to ``bind(0)`` (Linux: 32768)."""
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32_768


def server_port() -> int:
    """A free port for a name server, far from other tests' servers: a name server hands
    its ports out upward from its own, so two networks (pytest-xdist workers) whose
    servers sat on neighbouring ports would hand out the same ones. It is drawn below the
    kernel's ephemeral range, so that the ports the name server hands out are not taken
    meanwhile by a ``bind(0)`` elsewhere (a Dask cluster of the sweep tests, an HTTP
    server): that made a port of the fake board fail with "address conflict"."""
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    top = max(_ephemeral_low() - 1_000, 11_000)
    for _ in range(100):
        port = rng.randrange(10_000, top, 500)
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port
    return free_port()


def board_ini(path: Path, name: str, joints: int = 16) -> Path:
    """A yarpdev configuration of the fake right_arm board at port prefix ``name``."""
    path.write_text(
        "device controlBoard_nws_yarp\n"
        "subdevice fakeMotionControl\n"
        f"name {name}\n"
        "period 0.01\n"
        "[GENERAL]\n"
        f"Joints {joints}\n"
        "[LIMITS]\n"
        f"Max {' '.join(str(v) for v in LIMITS_MAX[:joints])}\n"
        f"Min {' '.join(str(v) for v in LIMITS_MIN[:joints])}\n",
        encoding="utf-8",
    )
    return path


class YarpNetwork:
    """A name server on a free loopback port, and the devices started on it.

    Parameters
    ----------
    root : path
        A private folder (HOME, YARP_CONF and the devices' logs go there).

    Attributes
    ----------
    env : dict
        The environment every YARP process (and this one) uses.
    """

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.procs: dict[str, subprocess.Popen] = {}
        self._saved: dict[str, str | None] = {}
        conf = self.root / "conf"
        conf.mkdir(parents=True, exist_ok=True)
        self.port = server_port()
        self.env = dict(
            os.environ,
            HOME=str(self.root),
            YARP_CONF=str(conf),
            YARP_IP="127.0.0.1",
            PYTHONUNBUFFERED="1",
        )
        self.env.pop("YARP_NAMESPACE", None)

    # ------------------------------------------------------------------ life
    def start(self) -> YarpNetwork:
        """Write the configuration, start ``yarpserver --read``, wait until it answers,
        and point this process's environment at it."""
        subprocess.run(
            ["yarp", "conf", "127.0.0.1", str(self.port)],
            env=self.env,
            check=True,
            capture_output=True,
            timeout=30,
        )
        self._spawn(
            "yarpserver",
            ["yarpserver", "--ip", "127.0.0.1", "--socket", str(self.port), "--read"],
        )
        self._wait(lambda: self._answers(), 30, "yarpserver to answer")
        for key in ("HOME", "YARP_CONF", "YARP_IP"):
            self._saved[key] = os.environ.get(key)
            os.environ[key] = self.env[key]
        return self

    def close(self) -> None:
        """Stop every device, then the name server; restore the environment."""
        for name in reversed(list(self.procs)):
            self.stop(name)
        for key, value in self._saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved.clear()

    def __enter__(self) -> YarpNetwork:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ devices
    def board(self, name: str, joints: int = 16) -> subprocess.Popen:
        """The fake control board at ``name`` (e.g. ``/icubSim/right_arm``), once its
        ports are registered."""
        ini = board_ini(self.root / f"board{name.replace('/', '_')}.ini", name, joints)
        proc = self._spawn(f"board {name}", ["yarpdev", "--from", str(ini)])
        self.wait_ports(f"{name}/rpc:i", f"{name}/state:o")
        return proc

    def camera(self, name: str, width: int = 320, height: int = 240) -> subprocess.Popen:
        """The fake camera at ``name`` (e.g. ``/icubSim/cam/right``), once registered."""
        proc = self._spawn(
            f"camera {name}",
            [
                "yarpdev",
                "--device",
                "frameGrabber_nws_yarp",
                "--subdevice",
                "fakeFrameGrabber",
                "--name",
                name,
                "--width",
                str(width),
                "--height",
                str(height),
                "--fakeFrameGrabber_rpc_port",  # its own rpc port has a fixed name otherwise
                f"{name}/fake/rpc",
            ],
        )
        self.wait_ports(name)
        return proc

    def stop(self, name: str, kill: bool = False) -> None:
        """End the process ``name`` (SIGKILL with ``kill``: a device that dies)."""
        proc = self.procs.pop(name, None)
        if proc is None or proc.poll() is not None:
            return
        if kill:
            proc.kill()
        else:
            proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)

    def kill(self, name: str) -> None:
        self.stop(name, kill=True)

    def exists(self, port: str) -> bool:
        r = subprocess.run(["yarp", "exists", port], env=self.env, capture_output=True, timeout=20)
        return r.returncode == 0

    def wait_ports(self, *ports: str, timeout: float = 60.0) -> None:
        for port in ports:
            self._wait(lambda p=port: self.exists(p), timeout, f"the port {port}")

    def log(self, name: str) -> str:
        path = self.root / f"{name.replace('/', '_').replace(' ', '_')}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    # ------------------------------------------------------------------ helpers
    def _spawn(self, name: str, cmd: list[str]) -> subprocess.Popen:
        log = open(self.root / f"{name.replace('/', '_').replace(' ', '_')}.log", "w")
        proc = subprocess.Popen(
            cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
        )
        log.close()
        self.procs[name] = proc
        return proc

    def _answers(self) -> bool:
        r = subprocess.run(["yarp", "where"], env=self.env, capture_output=True, timeout=20)
        return r.returncode == 0 and b"127.0.0.1" in r.stdout + r.stderr

    def _wait(self, ok, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for name, proc in self.procs.items():
                if proc.poll() is not None:
                    raise RuntimeError(
                        f"{name} ended ({proc.returncode}): {self.log(name)[-2000:]}"
                    )
            if ok():
                return
            time.sleep(0.2)
        raise TimeoutError(f"timed out waiting for {what}")
