"""One experiment, end to end: build the world, perception, model and tutor; run the
protocol; write the run folder; draw Figure 5.

This is what ``aara demo`` and ``aara run`` call.
"""

from __future__ import annotations

import platform
import sys
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import Any

from aara.experiment.loop import Experiment
from aara.experiment.protocol import Protocol
from aara.experiment.records import RunWriter
from aara.model import AARA, Params
from aara.tutor.scripted import ScriptedTutor, TutorTiming
from aara.world.base import UNITS, Embodiment

WORLDS = ("mujoco", "abstract")


def make_world(name: str, **mujoco_options: Any) -> Embodiment:
    """The embedded worlds: ``"mujoco"`` (the simulated iCub; default) or ``"abstract"``.

    ``mujoco_options`` go to :class:`~aara.world.mujoco_world.MujocoTabletop` (e.g.
    ``scene_size``).
    """
    if name == "mujoco":
        from aara.world.mujoco_world import MujocoTabletop

        return MujocoTabletop(**mujoco_options)
    if name == "abstract":
        from aara.world.abstract import AbstractTabletop

        return AbstractTabletop()
    raise ValueError(f"unknown world {name!r}; expected one of {WORLDS}")


def versions() -> dict[str, str]:
    """Versions of everything whose numbers can change a run's results."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("aara", "numpy", "mujoco", "icub-models", "gymnasium", "pyarrow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def run_experiment(
    out: str | Path,
    seed: int = 0,
    world: str = "mujoco",
    params: Params | None = None,
    timing: TutorTiming | None = None,
    protocol: Protocol | None = None,
    max_steps: int = 60_000,
    progress: bool = False,
    overwrite: bool = False,
    figure: bool = True,
) -> dict[str, Any]:
    """Run the paper's experiment (or ``protocol``) with ``seed``; returns the summary.

    The same seed seeds the world and the model's offsets b. Everything is written to
    the run folder ``out`` (see :mod:`aara.experiment.records`).
    """
    from aara.perception import Perception

    params = params or Params.paper()
    timing = timing or TutorTiming()
    protocol = protocol or Protocol.paper()
    perception = Perception()
    env = make_world(world)
    model = AARA(perception.n_elements, UNITS, params=params, seed=seed)
    config = {
        "seed": seed,
        "world": world,
        "world_info": asdict(env.info),
        "units": UNITS,
        "n_abstractions": perception.n_elements,
        "params": params.to_dict(),
        "model_seed": model.seed,
        "tutor": {"kind": "scripted", "timing": asdict(timing)},
        "protocol": protocol.to_dict(),
        "max_steps": max_steps,
        "versions": versions(),
        "argv": sys.argv,
    }
    writer = RunWriter(out, config, overwrite=overwrite)
    exp = Experiment(
        env,
        perception,
        model,
        ScriptedTutor(timing),
        protocol,
        writer,
        seed=seed,
        max_steps=max_steps,
    )
    bar = _progress_bar(seed) if progress else None
    try:
        summary = exp.run(progress=bar.update if bar else None)
    finally:
        if bar:
            bar.close()
        env.close()
    if figure:
        from aara.experiment.figures import figure5

        figure5(Path(out), Path(out) / "figure5.png")
    return summary


class _progress_bar:
    """A tqdm bar: time-steps, environment, trial and NPs so far."""

    def __init__(self, seed: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(unit=" steps", desc=f"seed {seed}", dynamic_ncols=True, mininterval=0.5)
        self.last = 0

    def update(self, info: dict[str, Any]) -> None:
        self.bar.update(info["t"] - self.last)
        self.last = info["t"]
        self.bar.set_postfix_str(
            f"visit {info['visit']}/{info['n_visits']} {info['env']}#{info['occurrence']} "
            f"trial {info['trial']}  NPs +{info['np_positive']}/-{info['np_negative']}",
            refresh=False,
        )

    def close(self) -> None:
        self.bar.close()
