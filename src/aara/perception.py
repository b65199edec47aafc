"""The perceptual system P: abstraction elements from the eye and the hand (docs/design.md §3).

Layout of the vector ``p`` (0-based), for a grid of ``cols`` x ``rows`` cells per hue
(the paper's: 16 x 12, P = 6 + 2 * 192 = 390, the default):

- ``p[0:6]`` proprioceptive, from the hand's encoders (``p0`` ... ``p5``);
- then the green cells, then the blue ones: the image is cut into ``cols`` columns x
  ``rows`` rows of cells (20 x 20 px for the iCub's 320 x 240 at 16 x 12), numbered
  column-major, ``cell = col * rows + row``; each element is the fraction of the cell's
  pixels whose colour has the target hue (HSV thresholds). Green cell ``c`` is
  ``p[6 + c]`` (named ``g<c>``), blue cell ``c`` is ``p[6 + cols * rows + c]``
  (``b<c>``). At 16 x 12 that is ``p[6:198]`` green and ``p[198:390]`` blue; with green
  first and column-major order, the green ball at POS1 lights elements near the paper's
  own (124, 125, 136, 137 in its 1-based numbering).

The grid is a parameter of the perceptual system (``Perception(grid=(32, 24))``,
:class:`Grid`): a grid other than the paper's must divide the frame (cells of whole,
equal pixels: 10 x 10 px for 32 x 24 on 320 x 240, 5 x 5 for 64 x 48), else the frame is
refused when it arrives. The paper's 16 x 12 grid adapts to any frame of at least
16 x 12 pixels, as it always has (cells of ``H/12`` x ``W/16`` px, rounded to whole
pixels), so that a camera of any size can be used with the paper's P. The thresholds of a
colour are expressed without division on integers, so the whole image is classified in a
few vectorised passes, and the cells are counted by two small matrix products (about
0.4 ms for 320 x 240; see ``benchmarks/bench_world.py``).

The module constants (``GRID_COLS``, ``GRID_ROWS``, ``N_CELLS``, ``GREEN0``, ``BLUE0``,
``N_ELEMENTS``) are the paper's grid; what follows a run's grid reads it from the
:class:`Perception` (or its :class:`Grid`), and the naming functions take ``grid=``.

Perception only produces fractions; the threshold α that decides which elements an NP
changes is the model's parameter (``aara.model.Params``), not used here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aara.world.base import Observation

#: Number of proprioceptive elements, and the paper's grid of visual cells per colour.
N_PROPRIO = 6
GRID_COLS = 16
GRID_ROWS = 12
N_CELLS = GRID_COLS * GRID_ROWS
#: First element of each colour (the paper's grid).
GREEN0 = N_PROPRIO
BLUE0 = N_PROPRIO + N_CELLS
N_ELEMENTS = N_PROPRIO + 2 * N_CELLS  # 390
#: The most columns or rows a grid may have (a cell of one pixel of a 4096-wide frame).
MAX_GRID = 4096


@dataclass(frozen=True)
class Grid:
    """The grid of visual cells per hue: ``cols`` columns x ``rows`` rows.

    The paper's is 16 x 12 (the default; :data:`PAPER_GRID`). Cells are numbered
    column-major, ``cell = col * rows + row``; the elements are the 6 proprioceptive ones,
    then one green element per cell, then one blue.

    Raises
    ------
    ValueError
        ``cols`` or ``rows`` not an integer in 1..:data:`MAX_GRID`.
    """

    cols: int = GRID_COLS
    rows: int = GRID_ROWS

    def __post_init__(self) -> None:
        for name in ("cols", "rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 1 <= v <= MAX_GRID:
                raise ValueError(f"grid: {name} must be an integer in 1..{MAX_GRID}, got {v!r}")
            object.__setattr__(self, name, int(v))

    @classmethod
    def of(cls, value: Grid | tuple[int, int] | list[int] | str) -> Grid:
        """A grid from a :class:`Grid`, a pair ``(cols, rows)`` or a string ``"32x24"``.

        Raises
        ------
        ValueError
            Anything else, or a bad number of columns or rows.
        """
        if isinstance(value, Grid):
            return value
        if isinstance(value, str):
            return cls.parse(value)
        if isinstance(value, tuple | list) and len(value) == 2:
            return cls(*value)
        raise ValueError(f"grid must be (cols, rows), e.g. (32, 24), got {value!r}")

    @classmethod
    def parse(cls, text: str) -> Grid:
        """A grid from ``"COLSxROWS"`` (e.g. ``"32x24"``).

        Raises
        ------
        ValueError
            Not of that form, or a bad number of columns or rows.
        """
        parts = text.strip().lower().split("x") if isinstance(text, str) else []
        if len(parts) != 2 or not all(p.strip().isascii() and p.strip().isdigit() for p in parts):
            raise ValueError(f"grid must be COLSxROWS, e.g. 32x24, got {text!r}")
        return cls(int(parts[0]), int(parts[1]))

    def __str__(self) -> str:
        return f"{self.cols}x{self.rows}"

    def to_list(self) -> list[int]:
        """``[cols, rows]``, as ``config.json`` records it."""
        return [self.cols, self.rows]

    @property
    def n_cells(self) -> int:
        """Cells per hue."""
        return self.cols * self.rows

    @property
    def green0(self) -> int:
        """The first green element."""
        return N_PROPRIO

    @property
    def blue0(self) -> int:
        """The first blue element."""
        return N_PROPRIO + self.n_cells

    @property
    def n_elements(self) -> int:
        """P: the 6 proprioceptive elements and a green and a blue one per cell."""
        return N_PROPRIO + 2 * self.n_cells

    def element_name(self, index: int) -> str:
        """Name of an element: ``p0``..``p5``, ``g0``.., ``b0``.. (one per cell)."""
        if isinstance(index, bool) or not 0 <= index < self.n_elements:
            raise ValueError(f"element index {index} outside 0..{self.n_elements - 1}")
        if index < self.green0:
            return f"p{index}"
        if index < self.blue0:
            return f"g{index - self.green0}"
        return f"b{index - self.blue0}"

    def element_index(self, name: str) -> int:
        """Inverse of :meth:`element_name`."""
        kind, num = name[:1], name[1:]
        if kind not in ("p", "g", "b") or not num.isdigit():
            raise ValueError(f"bad element name {name!r}")
        i = int(num)
        limit = N_PROPRIO if kind == "p" else self.n_cells
        if i >= limit:
            raise ValueError(f"bad element name {name!r} (grid {self})")
        return {"p": 0, "g": self.green0, "b": self.blue0}[kind] + i

    def cell_of(self, index: int) -> tuple[int, int]:
        """(column, row) of a visual element's cell (0-based, column 0 at the left)."""
        if not self.green0 <= index < self.n_elements:
            raise ValueError(f"element {index} is not visual")
        c = (index - self.green0) % self.n_cells
        return c // self.rows, c % self.rows

    def check_frame(self, height: int, width: int) -> None:
        """Refuse a frame this grid cannot cut into cells.

        Any grid takes a frame it divides (cells of whole, equal pixels); the paper's
        also any frame of at least 16 x 12 pixels (rounded cells, as it always has).

        Raises
        ------
        ValueError
            The frame is smaller than the grid, or (a grid other than the paper's) its
            height is not a multiple of ``rows`` or its width of ``cols``.
        """
        if height < self.rows or width < self.cols:
            raise ValueError(
                f"image {(height, width)} is smaller than the {self.rows} x {self.cols} grid"
            )
        if self != PAPER_GRID and (height % self.rows or width % self.cols):
            raise ValueError(
                f"grid {self} does not divide the {width} x {height} frame into whole cells "
                f"(width {width} / {self.cols} columns, height {height} / {self.rows} rows); "
                "a grid other than the paper's 16x12 must divide the frame"
            )

    def edges(self, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel edges of the grid's rows (``rows + 1`` values) and columns (``cols + 1``)."""
        r = np.round(np.linspace(0, height, self.rows + 1)).astype(int)
        c = np.round(np.linspace(0, width, self.cols + 1)).astype(int)
        return r, c


#: The paper's grid, 16 x 12 cells per hue (P = 390).
PAPER_GRID = Grid()


@dataclass(frozen=True)
class Hue:
    """A colour class in HSV: hue between ``lo`` and ``hi`` (degrees), saturation at
    least ``s_min`` and value at least ``v_min`` (both 0..1).

    The hue range must lie inside one 120° sector of the colour's dominant channel
    (green: 60-180°, blue: 180-300°, red: 300-60°).
    """

    lo: float
    hi: float
    s_min: float = 0.40
    v_min: float = 0.15


GREEN = Hue(85.0, 165.0)
BLUE = Hue(195.0, 265.0)

#: For each dominant channel: its index, the sector centre (degrees), and the two
#: channels whose difference gives the hue inside the sector.
_SECTORS = {0: (0, 0.0, 1, 2), 1: (1, 120.0, 2, 0), 2: (2, 240.0, 0, 1)}


def _sector(h: Hue) -> tuple[int, float, float]:
    mid = (h.lo + h.hi) / 2 % 360
    ch = int(((mid + 60) % 360) // 120)
    centre = _SECTORS[ch][1]
    lo = (h.lo - centre + 180) % 360 - 180
    hi = lo + (h.hi - h.lo)
    if not (-60 <= lo <= hi <= 60):
        raise ValueError(f"hue range {h.lo}-{h.hi}° is not inside one 120° sector")
    return ch, lo / 60.0, hi / 60.0


def element_name(index: int, grid: Grid | tuple[int, int] = PAPER_GRID) -> str:
    """Name of an element: ``p0``..``p5``, ``g0``..``g191``, ``b0``..``b191`` (the paper's
    grid; another ``grid`` has one ``g`` and one ``b`` per cell)."""
    return Grid.of(grid).element_name(index)


def element_index(name: str, grid: Grid | tuple[int, int] = PAPER_GRID) -> int:
    """Inverse of :func:`element_name`."""
    return Grid.of(grid).element_index(name)


def cell_of(index: int, grid: Grid | tuple[int, int] = PAPER_GRID) -> tuple[int, int]:
    """(column, row) of a visual element's cell (0-based, column 0 at the left)."""
    return Grid.of(grid).cell_of(index)


class Perception:
    """The perceptual system P of docs/design.md §3: ``n_elements`` elements in [0, 1]
    (390 on the paper's grid).

    Parameters
    ----------
    green, blue : Hue
        The two target hues.
    closed_min : float
        A still hand whose closure is at least this has *closed on nothing* (``p0``).
    grip_min : float
        A still hand whose closure is between this and ``closed_min`` has *closed
        around an object* (``p1``): the fingers stopped early, on the object.
    still : float
        The hand is still (has *finished* moving) when every closure speed is below
        this (1/s).
    release : float
        An element on stays on while the hand opens until its closure falls below this.
    grid : Grid or (int, int)
        Cells per hue, ``(cols, rows)`` (default the paper's ``(16, 12)``: P = 390;
        ``(32, 24)``: P = 1542; ``(64, 48)``: P = 6150). A grid other than the paper's must
        divide the frame; a frame it does not divide is refused when it arrives.

    Attributes
    ----------
    grid : Grid
    n_elements : int
        P, ``6 + 2 * cols * rows``.

    Raises
    ------
    ValueError
        A hue range outside one sector; a bad grid (not two integers in 1..4096).

    Notes
    -----
    Proprioception (docs/design.md §3; the paper says only that one element signals hand closure
    and none exceeds 0.3 with the hand open):

    - ``p0`` = 1 when the hand has *finished closing on nothing* (closure encoder at
      least ``closed_min`` and still), else 0;
    - ``p1`` = 1 when it has *finished closing around an object* (closure stopped in the
      middle band ``[grip_min, closed_min)``, still), else 0;
    - ``p2`` ... ``p5`` are 0 in this embodiment (kept for the paper's count of 6).

    Both are 0 while the hand closes and once it is open. They switch on only once the
    hand has *finished* closing: a graded element that rose during the motion would
    change the context of the reaction in progress, and the hand was seen to reverse
    halfway, again and again, never grasping (docs/design.md §3). ``p0`` against ``p1`` is what
    tells "closed empty over the ball" (must open) from "holding the ball" (must stay
    closed): on a real iCub too, a grasp is read from fingers that stopped early.

    **Opening (our reading, beyond the paper; docs/design.md §3).** An element that is
    on stays on while the hand opens, until the closure falls below ``release`` (the
    fingers are clear of the object: the simulated hand lets go of a ball there). For
    the same reason as above: the context of the reaction in progress must not change as
    it starts. Without it, an NP for a hand that starts opening mid-carry reached the
    model one step later with ``p1`` already off, so it could never undo the ``p1``
    association that made the hand open; the punishment and the reward at POS2 then
    repeated on every trial and the visit never ended (seeds 3, 4, 6 of the first
    10-seed run; see ``docs/interpretations.md``). This makes the perception stateful in
    this one respect: call :meth:`reset` when the world is reset.

    With several closure encoders (a real hand), the mean closure and the mean speed are
    used.
    """

    def __init__(
        self,
        green: Hue = GREEN,
        blue: Hue = BLUE,
        closed_min: float = 0.9,
        grip_min: float = 0.3,
        still: float = 0.05,
        release: float = 0.35,
        grid: Grid | tuple[int, int] = PAPER_GRID,
    ):
        self.grid = Grid.of(grid)
        self.n_elements = self.grid.n_elements
        self.green = green
        self.blue = blue
        self._sectors = (_sector(green), _sector(blue))
        self.closed_min = closed_min
        self.grip_min = grip_min
        self.still = still
        self.release = release
        self._latched: int | None = None  # the closure element kept on while opening
        self._edges_cache: dict[tuple[int, int], tuple] = {}

    def reset(self) -> None:
        """Forget the hand's last closure (call when the world is reset)."""
        self._latched = None

    def __call__(self, obs: Observation) -> np.ndarray:
        """The ``n_elements`` elements of an :class:`~aara.world.base.Observation`."""
        return self.from_arrays(obs.image, obs.hand, obs.hand_velocity)

    def from_arrays(
        self,
        image: np.ndarray,
        hand: np.ndarray | None = None,
        hand_velocity: np.ndarray | None = None,
    ) -> np.ndarray:
        """The ``n_elements`` elements from a raw RGB frame and, optionally, the hand's
        encoders.

        Parameters
        ----------
        image : numpy.ndarray
            RGB frame, shape (H, W, 3), dtype uint8, at least the grid's rows x cols
            pixels; for a grid other than the paper's, H a multiple of its rows and W of
            its columns.
        hand : array-like or None
            Closure encoders normalised to [0, 1] (0 open); ``None``: proprioception 0.
        hand_velocity : array-like or None
            Their time derivatives (1/s); ``None`` counts as still.

        Returns
        -------
        numpy.ndarray
            Shape (n_elements,), float64, values in [0, 1].

        Raises
        ------
        ValueError
            Not an RGB uint8 frame, or one the grid cannot cut (:meth:`Grid.check_frame`).
        """
        g, b = self.visual(image)
        p = np.zeros(self.n_elements)
        p[:N_PROPRIO] = self.proprioception(hand, hand_velocity)
        p[self.grid.green0 : self.grid.blue0] = g
        p[self.grid.blue0 :] = b
        return p

    def element_name(self, index: int) -> str:
        """Name of an element on this perception's grid (:meth:`Grid.element_name`)."""
        return self.grid.element_name(index)

    def element_index(self, name: str) -> int:
        """Index of a named element on this perception's grid (:meth:`Grid.element_index`)."""
        return self.grid.element_index(name)

    def check_frame(self, height: int, width: int) -> None:
        """Refuse a frame size the grid cannot cut (:meth:`Grid.check_frame`)."""
        self.grid.check_frame(height, width)

    def check_world(self, world: Any) -> None:
        """Refuse a world this perception cannot see, when the world says enough: one
        whose eye can be perceived only with other grids (its ``perception_grids``: the
        abstract and fast worlds paint whole cells of the paper's 16 x 12), or whose eye's
        frame (its ``eye_size``, or its layout's) the grid cannot cut.

        Raises
        ------
        ValueError
            Names the grid and why.
        """
        grids = getattr(world, "perception_grids", None)
        if grids is not None and (self.grid.cols, self.grid.rows) not in [tuple(g) for g in grids]:
            info = getattr(world, "info", None)
            name = getattr(info, "name", None) or type(world).__name__
            raise ValueError(
                f"grid {self.grid}: the world {name} can be perceived only with "
                + ", ".join(f"{c}x{r}" for c, r in grids)
                + " (its eye paints whole cells of that grid)"
            )
        eye = getattr(world, "eye_size", None) or getattr(
            getattr(world, "layout", None), "eye_size", None
        )
        if eye is not None:
            self.grid.check_frame(*eye)

    def proprioception(self, hand=None, hand_velocity=None) -> np.ndarray:
        """The 6 proprioceptive elements (see the class notes; updates the opening latch)."""
        out = np.zeros(N_PROPRIO)
        if hand is None:
            return out
        h = np.atleast_1d(np.asarray(hand, float))
        if h.size == 0:
            return out
        closure = float(h.mean())
        v = 0.0 if hand_velocity is None else float(np.mean(np.asarray(hand_velocity, float)))
        if abs(v) <= self.still:  # finished moving
            if closure >= self.closed_min:
                self._latched = 0
            elif closure >= self.grip_min:
                self._latched = 1
            else:
                self._latched = None
        elif v > 0 or closure < self.release:  # closing, or opened clear of the object
            self._latched = None
        if self._latched is not None:
            out[self._latched] = 1.0
        return out

    def masks(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Boolean (H, W) masks of the green and the blue pixels."""
        img = _check_image(image, self.grid)
        planes = np.ascontiguousarray(img.transpose(2, 0, 1), dtype=np.int16)  # (3, H, W)
        mx = np.maximum(np.maximum(planes[0], planes[1]), planes[2])
        mn = np.minimum(np.minimum(planes[0], planes[1]), planes[2])
        delta = mx - mn
        out = []
        for hue, (ch, lo, hi) in zip((self.green, self.blue), self._sectors, strict=True):
            _, _, a, b = _SECTORS[ch]
            m = planes[ch] == mx
            # saturation delta / mx >= s_min (in hundredths), value mx >= v_min
            m &= delta * 100 >= np.int16(round(hue.s_min * 100)) * mx
            m &= mx >= round(hue.v_min * 255)
            # hue inside the sector: (c_a - c_b) / delta in [lo, hi] (in 64ths); grey
            # pixels (delta 0) fail the saturation test already
            diff64 = (planes[a] - planes[b]) * 64
            m &= diff64 >= np.int16(round(lo * 64)) * delta
            m &= diff64 <= np.int16(round(hi * 64)) * delta
            out.append(m)
        return out[0], out[1]

    def visual(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The green and the blue elements of a frame, one per cell (column-major; 192
        each on the paper's grid)."""
        green, blue = self.masks(image)
        if self.grid == PAPER_GRID:  # any frame: rounded cells, by indicator matrices
            rows, cols, area = self._edges(*green.shape)
            both = np.stack([green, blue]).astype(np.float32)  # (2, H, W)
            frac = ((rows @ both) @ cols) / area  # cell counts (exact in float32) / cell area
        else:  # a frame the grid divides (checked): sums over whole, equal cells
            # (not matrix products: BLAS's threads made those 20 times slower at 32 x 24)
            (h, w), g = green.shape, self.grid
            ch, cw = h // g.rows, w // g.cols
            both = np.stack([green, blue]).view(np.uint8).reshape(2, g.rows, ch, g.cols, cw)
            frac = both.sum(axis=4, dtype=np.int32).sum(axis=2) / (ch * cw)
        # column-major: element = col * rows + row
        return frac[0].T.ravel(), frac[1].T.ravel()

    def _edges(self, h: int, w: int):
        """Row and column indicator matrices of the grid for a frame size, cell areas."""
        key = (h, w)
        if key not in self._edges_cache:
            r_edges, c_edges = self.grid.edges(h, w)
            rows = np.zeros((self.grid.rows, h), np.float32)
            cols = np.zeros((w, self.grid.cols), np.float32)
            for i in range(self.grid.rows):
                rows[i, r_edges[i] : r_edges[i + 1]] = 1.0
            for j in range(self.grid.cols):
                cols[c_edges[j] : c_edges[j + 1], j] = 1.0
            area = np.outer(np.diff(r_edges), np.diff(c_edges)).astype(float)
            self._edges_cache[key] = (rows, cols, area)
        return self._edges_cache[key]


def cell_edges(
    height: int, width: int, grid: Grid | tuple[int, int] = PAPER_GRID
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel edges of the grid's rows (13 values on the paper's grid) and columns (17)
    for a frame size."""
    return Grid.of(grid).edges(height, width)


def _check_image(image, grid: Grid = PAPER_GRID) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(
            f"expected an RGB uint8 image of shape (H, W, 3), got {img.dtype} {img.shape}"
        )
    grid.check_frame(img.shape[0], img.shape[1])
    return img


def perception_from(settings: Mapping[str, Any]) -> Perception:
    """A :class:`Perception` from a world's settings (hues as dicts of :class:`Hue`'s
    fields; ``grid`` as ``[cols, rows]``), e.g.
    :meth:`aara.world.yarp.embodiment.YarpTabletop.perception_settings`.

    Raises
    ------
    ValueError
        A hue range outside one sector, a bad grid, or an unknown setting.
    """
    kw = dict(settings)
    for colour in ("green", "blue"):
        if isinstance(kw.get(colour), Mapping):
            kw[colour] = Hue(**kw[colour])
    try:
        return Perception(**kw)
    except TypeError as exc:
        raise ValueError(f"perception settings {sorted(kw)}: {exc}") from None
