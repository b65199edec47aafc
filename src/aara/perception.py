"""The perceptual system P: 390 abstraction elements from the eye and the hand (docs/design.md §3).

Layout of the vector ``p`` (0-based):

- ``p[0:6]`` proprioceptive, from the hand's encoders (``p0`` ... ``p5``);
- ``p[6:198]`` green, ``p[198:390]`` blue: the image is cut into 16 columns x 12 rows
  of cells (20 x 20 px for the iCub's 320 x 240), numbered column-major,
  ``cell = col * 12 + row``; each element is the fraction of the cell's pixels whose
  colour has the target hue (HSV thresholds). Green cell ``c`` is ``p[6 + c]``
  (named ``g<c>``), blue cell ``c`` is ``p[198 + c]`` (``b<c>``). With green first and
  column-major order, the green ball at POS1 lights elements near the paper's own
  (124, 125, 136, 137 in its 1-based numbering).

Any RGB ``uint8`` frame of shape (H, W, 3) is accepted, from the simulator or a real
camera: the 16 x 12 grid adapts to the frame's size (cells of ``H/12`` x ``W/16`` px,
rounded to whole pixels). The thresholds of a colour are expressed without division on
integers, so the whole image is classified in a few vectorised passes, and the cells are
counted by two small matrix products (about 0.4 ms for 320 x 240; see
``benchmarks/bench_world.py``).

Perception only produces fractions; the threshold α that decides which elements an NP
changes is the model's parameter (``aara.model.Params``), not used here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aara.world.base import Observation

#: Number of proprioceptive elements, and the grid of visual cells per colour.
N_PROPRIO = 6
GRID_COLS = 16
GRID_ROWS = 12
N_CELLS = GRID_COLS * GRID_ROWS
#: First element of each colour.
GREEN0 = N_PROPRIO
BLUE0 = N_PROPRIO + N_CELLS
N_ELEMENTS = N_PROPRIO + 2 * N_CELLS  # 390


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


def element_name(index: int) -> str:
    """Name of an element: ``p0``..``p5``, ``g0``..``g191``, ``b0``..``b191``."""
    if not 0 <= index < N_ELEMENTS:
        raise ValueError(f"element index {index} outside 0..{N_ELEMENTS - 1}")
    if index < GREEN0:
        return f"p{index}"
    if index < BLUE0:
        return f"g{index - GREEN0}"
    return f"b{index - BLUE0}"


def element_index(name: str) -> int:
    """Inverse of :func:`element_name`."""
    kind, num = name[:1], name[1:]
    if kind not in ("p", "g", "b") or not num.isdigit():
        raise ValueError(f"bad element name {name!r}")
    i = int(num)
    limit = N_PROPRIO if kind == "p" else N_CELLS
    if i >= limit:
        raise ValueError(f"bad element name {name!r}")
    return {"p": 0, "g": GREEN0, "b": BLUE0}[kind] + i


def cell_of(index: int) -> tuple[int, int]:
    """(column, row) of a visual element's cell (0-based, column 0 at the left)."""
    if not GREEN0 <= index < N_ELEMENTS:
        raise ValueError(f"element {index} is not visual")
    c = (index - GREEN0) % N_CELLS
    return c // GRID_ROWS, c % GRID_ROWS


class Perception:
    """The perceptual system P of docs/design.md §3: 390 elements in [0, 1].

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

    n_elements = N_ELEMENTS

    def __init__(
        self,
        green: Hue = GREEN,
        blue: Hue = BLUE,
        closed_min: float = 0.9,
        grip_min: float = 0.3,
        still: float = 0.05,
        release: float = 0.35,
    ):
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
        """The 390 elements of an :class:`~aara.world.base.Observation`."""
        return self.from_arrays(obs.image, obs.hand, obs.hand_velocity)

    def from_arrays(
        self,
        image: np.ndarray,
        hand: np.ndarray | None = None,
        hand_velocity: np.ndarray | None = None,
    ) -> np.ndarray:
        """The 390 elements from a raw RGB frame and, optionally, the hand's encoders.

        Parameters
        ----------
        image : numpy.ndarray
            RGB frame, shape (H, W, 3), dtype uint8, H >= 12 and W >= 16.
        hand : array-like or None
            Closure encoders normalised to [0, 1] (0 open); ``None``: proprioception 0.
        hand_velocity : array-like or None
            Their time derivatives (1/s); ``None`` counts as still.

        Returns
        -------
        numpy.ndarray
            Shape (390,), float64, values in [0, 1].
        """
        p = np.zeros(N_ELEMENTS)
        p[:N_PROPRIO] = self.proprioception(hand, hand_velocity)
        g, b = self.visual(image)
        p[GREEN0:BLUE0] = g
        p[BLUE0:] = b
        return p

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
        img = _check_image(image)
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
        """The 192 green and 192 blue elements of a frame (column-major cells)."""
        green, blue = self.masks(image)
        rows, cols, area = self._edges(*green.shape)
        both = np.stack([green, blue]).astype(np.float32)  # (2, H, W)
        frac = ((rows @ both) @ cols) / area  # cell counts (exact in float32) / cell area
        # column-major: element = col * 12 + row
        return frac[0].T.ravel(), frac[1].T.ravel()

    def _edges(self, h: int, w: int):
        """Row and column indicator matrices of the grid for a frame size, cell areas."""
        key = (h, w)
        if key not in self._edges_cache:
            r_edges, c_edges = cell_edges(h, w)
            rows = np.zeros((GRID_ROWS, h), np.float32)
            cols = np.zeros((w, GRID_COLS), np.float32)
            for i in range(GRID_ROWS):
                rows[i, r_edges[i] : r_edges[i + 1]] = 1.0
            for j in range(GRID_COLS):
                cols[c_edges[j] : c_edges[j + 1], j] = 1.0
            area = np.outer(np.diff(r_edges), np.diff(c_edges)).astype(float)
            self._edges_cache[key] = (rows, cols, area)
        return self._edges_cache[key]


def cell_edges(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel edges of the grid's rows (13 values) and columns (17) for a frame size."""
    rows = np.round(np.linspace(0, height, GRID_ROWS + 1)).astype(int)
    cols = np.round(np.linspace(0, width, GRID_COLS + 1)).astype(int)
    return rows, cols


def _check_image(image) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(
            f"expected an RGB uint8 image of shape (H, W, 3), got {img.dtype} {img.shape}"
        )
    if img.shape[0] < GRID_ROWS or img.shape[1] < GRID_COLS:
        raise ValueError(
            f"image {img.shape[:2]} is smaller than the {GRID_ROWS} x {GRID_COLS} grid"
        )
    return img


def perception_from(settings: Mapping[str, Any]) -> Perception:
    """A :class:`Perception` from a world's settings (hues as dicts of :class:`Hue`'s
    fields), e.g. :meth:`aara.world.yarp.embodiment.YarpTabletop.perception_settings`.

    Raises
    ------
    ValueError
        A hue range outside one sector, or an unknown setting.
    """
    kw = dict(settings)
    for colour in ("green", "blue"):
        if isinstance(kw.get(colour), Mapping):
            kw[colour] = Hue(**kw[colour])
    try:
        return Perception(**kw)
    except TypeError as exc:
        raise ValueError(f"perception settings {sorted(kw)}: {exc}") from None
