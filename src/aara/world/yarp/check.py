"""``aara yarp check``: connect to the robot, read everything, move nothing.

Reads the control board's axes (names, encoders, position and velocity limits) and one
camera frame, checks the configuration file against the board's limits, and prints what
it found. It never sets a control mode, a speed or a position.

Exit status: 0 everything was read and the configuration fits; 1 the robot answered but
the configuration does not fit it (each problem listed); 2 nothing to check: YARP
missing, no name server, no board or no camera at the ports, or a bad configuration file
(one line on stderr).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from aara.world.yarp.config import ConfigError, check_against_board, load_config


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="aara yarp check",
        description="Connect to the robot over YARP, read every axis of its right_arm "
        "control board (encoder, position and velocity limits) and one frame of its right "
        "eye, and check the configuration file against the board's limits. Nothing moves.",
    )
    ap.add_argument(
        "--robot",
        default="icub",
        help="the robot's port prefix: icub (default) or icubSim (iCub_SIM)",
    )
    ap.add_argument(
        "--config",
        metavar="FILE",
        help="the configuration file (default: the package's icub.toml)",
    )
    return ap


def check(robot: str, config: str | None = None, out=None) -> int:
    """Run the check, printing to ``out`` (default stdout); returns the exit status.

    Raises
    ------
    ConfigError, ValueError
        A bad configuration file or robot name.
    aara.world.yarp.board.YarpError
        YARP is missing, or the board or the camera cannot be reached.
    """
    from aara.world.yarp.board import Board, local_name
    from aara.world.yarp.camera import Camera

    out = sys.stdout if out is None else out
    cfg = load_config(config)
    board_port, camera_port = cfg.ports(robot)
    board = Board(board_port, local_name(cfg.local, "check/right_arm"), cfg.connection_timeout)
    try:
        limits = board.limits()
        names = board.axis_names()
        q = board.encoders()
        camera = Camera(camera_port, local_name(cfg.local, "check/cam:i"), (cfg.height, cfg.width))
        try:
            t0 = time.monotonic()
            frame = camera.wait(max(cfg.frame_timeout, 2.0))
            waited = time.monotonic() - t0
        finally:
            camera.close()
    finally:
        board.close()
    print(f"configuration: {cfg.source}", file=out)
    print(f"board {board_port}: {board.axes} axes (nothing was moved)", file=out)
    print(f"  {'axis':>4}  {'name':<18}{'encoder':>9}{'min':>9}{'max':>9}{'vel max':>9}", file=out)
    for a in range(board.axes):
        lo, hi = limits.position[a]
        role = "arm" if a in cfg.arm_axes else "hand" if a in cfg.hand_axes else ""
        print(
            f"  {a:>4}  {names[a][:17]:<18}{q[a]:>9.2f}{lo:>9.2f}{hi:>9.2f}"
            f"{limits.velocity[a][1]:>9.2f}  {role}",
            file=out,
        )
    h, w = frame.shape[:2]
    mean = np.round(frame.reshape(-1, 3).mean(axis=0), 1)
    print(
        f"camera {camera_port}: a {w}x{h} frame in {waited * 1000:.0f} ms "
        f"(mean RGB {mean[0]:g}, {mean[1]:g}, {mean[2]:g})",
        file=out,
    )
    problems = check_against_board(cfg, board.axes, limits)
    if problems:
        print(f"the configuration does not fit this board ({len(problems)}):", file=out)
        for why in problems:
            print(f"  - {why}", file=out)
        return 1
    print("the configuration fits the board's limits", file=out)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``aara yarp check``; returns the exit status (see the module docstring)."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    # YARP's own log (on stdout) would interleave with the report; set YARP_QUIET=0 to
    # see it
    os.environ.setdefault("YARP_QUIET", "1")
    from aara.world.yarp.board import YarpError

    try:
        return check(args.robot, args.config)
    except (YarpError, ConfigError, ValueError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2


def yarp_main(argv: list[str] | None = None) -> int:
    """``aara yarp SUBCOMMAND``: only ``check`` so far."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["check"]:
        return main(argv[1:])
    if argv[:1] in (["-h"], ["--help"]):
        print("usage: aara yarp check [--robot ROBOT] [--config FILE]\n\n" + __doc__.strip())
        return 0
    print(
        "aara yarp: error: expected the subcommand 'check' (see aara yarp check --help)",
        file=sys.stderr,
    )
    return 2


if __name__ == "__main__":
    sys.exit(main())
