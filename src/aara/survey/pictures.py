"""Pictures for the README: the scene, and the eye's view with the arm at each posture.

``python -m aara.survey.pictures [--out docs/images]`` (or ``aara pictures``) writes

- ``scene.png``: the view for people (480 x 640), the arm over the green ball at POS1,
  the blue ball at POS3;
- ``eye_POS1.png``, ``eye_POS2.png``, ``eye_POS5.png``, ``eye_POS6.png``: what the
  right eye sees (320 x 240, drawn at twice the size) with the same balls and the arm at
  each posture, the hand open, with the 16 x 12 grid of the perceptual system and the
  cells whose green or blue fraction is >= α outlined and named (``g68`` is green
  element 68, column 5, row 8: cell = col * 12 + row). ``--grid 32x24`` draws another
  grid of the perceptual system (docs/design.md §3), its cells named on it
  (cell = col * 24 + row).

The images are rendered from the simulation, not drawn by hand.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from aara.world.base import ARM_POSTURES

if TYPE_CHECKING:
    from aara.perception import Grid

BALLS = {"green": "POS1", "blue": "POS3"}


def eye_figure(
    image: np.ndarray,
    p: np.ndarray,
    alpha: float,
    title: str,
    path: Path,
    grid: Grid | tuple[int, int] = (16, 12),
) -> None:
    """Save an eye image, twice its size, with the grid and the active cells named.

    ``p`` is the perception of ``image`` on ``grid`` (default the paper's 16 x 12).

    Raises
    ------
    ValueError
        ``p`` is not of the grid's length, or ``grid`` cannot cut ``image``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from aara.perception import Grid

    g = Grid.of(grid)
    h, w = image.shape[:2]
    g.check_frame(h, w)
    if len(p) != g.n_elements:
        raise ValueError(f"p has {len(p)} elements, not the {g.n_elements} of the grid {g}")
    rows, cols = g.edges(h, w)
    fig = plt.figure(figsize=(2 * w / 100, 2 * h / 100 + 0.4), dpi=100)
    ax = fig.add_axes((0, 0, 1, 2 * h / (2 * h + 40)))
    ax.imshow(image, extent=(0, w, h, 0), interpolation="nearest")
    for x in cols:
        ax.axvline(x, color="white", lw=0.4, alpha=0.5)
    for y in rows:
        ax.axhline(y, color="white", lw=0.4, alpha=0.5)
    for base, colour in ((g.green0, "#00ff66"), (g.blue0, "#33ccff")):
        for c in np.flatnonzero(p[base : base + g.n_cells] >= alpha):
            col, row = divmod(int(c), g.rows)
            x0, y0 = cols[col], rows[row]
            ax.add_patch(
                Rectangle(
                    (x0, y0), cols[col + 1] - x0, rows[row + 1] - y0, fill=False, ec=colour, lw=1.6
                )
            )
            ax.text(
                x0 + 1.5,
                y0 + 6,
                g.element_name(base + int(c)),
                color="white",
                fontsize=6,
                bbox={"facecolor": "black", "alpha": 0.5, "pad": 0.5, "lw": 0},
            )
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.axis("off")
    fig.text(0.01, 1 - 0.2 / (2 * h / 100 + 0.4), title, fontsize=9, va="center")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_pictures(
    out: str | Path = "docs/images",
    world=None,
    alpha: float | None = None,
    grid: Grid | tuple[int, int] | str = (16, 12),
) -> list[Path]:
    """Render and write the pictures; returns their paths.

    ``grid`` is the perceptual system's (default the paper's 16 x 12; another must divide
    the eye's frame, checked before anything is written).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aara.perception import Perception
    from aara.survey.visibility import default_alpha
    from aara.world.mujoco_world import MujocoTabletop

    perception = Perception(grid=grid)  # a bad grid: refused before anything is written
    out = Path(out)
    alpha = default_alpha() if alpha is None else alpha
    own = world is None
    world = MujocoTabletop() if own else world
    written = []
    try:
        perception.check_world(world)  # a grid the eye's frame does not take
        out.mkdir(parents=True, exist_ok=True)
        for posture in ARM_POSTURES:
            world.stage(arm=posture, hand="open", balls=BALLS)
            for _ in range(5):
                obs = world.advance()
            p = perception(obs)
            names = " ".join(perception.element_name(i) for i in np.flatnonzero(p >= alpha))
            path = out / f"eye_{posture}.png"
            eye_figure(
                obs.image,
                p,
                alpha,
                f"right eye, arm at {posture}, hand open; >= {alpha}: {names}",
                path,
                perception.grid,
            )
            written.append(path)
        world.stage(arm="POS1", hand="open", balls=BALLS)
        for _ in range(5):
            world.advance()
        path = out / "scene.png"
        plt.imsave(path, world.render())
        written.append(path)
    finally:
        if own:
            world.close()
    return written


def main(argv: list[str] | None = None) -> int:
    """Write the scene and eye-view pictures (``aara pictures``)."""
    ap = argparse.ArgumentParser(
        prog="aara pictures",
        description="Render the scene and the right eye's view with the arm at each posture "
        "(grid and active cells drawn) into PNG files.",
    )
    from aara.argtypes import out_folder

    ap.add_argument(
        "--out", type=out_folder, default="docs/images", help="folder (default: docs/images)"
    )
    ap.add_argument(
        "--grid",
        type=_grid,
        default="16x12",
        metavar="COLSxROWS",
        help="the perceptual system's cells per hue drawn (default 16x12, the paper's; "
        "e.g. 32x24, 64x48: any grid that divides the eye's 320 x 240)",
    )
    args = ap.parse_args(argv)
    for path in write_pictures(args.out, grid=args.grid):
        print(path)
    return 0


def _grid(text: str) -> str:
    """``--grid``: ``COLSxROWS`` that divides the MuJoCo eye's frame."""
    from aara.perception import Grid
    from aara.world.mujoco_scene import DEFAULT_LAYOUT

    try:
        g = Grid.parse(text)
        g.check_frame(*DEFAULT_LAYOUT.eye_size)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return str(g)


if __name__ == "__main__":
    raise SystemExit(main())
