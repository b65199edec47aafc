"""The scripted tutor's reward policy: named choices, and presets of them by name.

The paper states no rule for the tutor's rewards; its narrative (section IV-A) gives
four: the hand "rewarded" at time-step 8 because it "was already positioned
appropriately"; the arm corrected "until the appropriate reaction-state was selected, and
the open hand moved over the ball at time-step 91", then "at time-step 107 a positive NP
was applied to the arm"; at POS2 "the arm-unit was then 'rewarded' and the hand was
'punished'"; and no reward of the hand after it closes on the ball or lets it go. A
:class:`RewardPolicy` makes each reading a named, documented choice, and
:data:`TUTOR_PRESETS` names the combinations (docs/design.md §4, "Reward presets").

This is the tutor's alone: the model (μ, λ, α, |n|, K) is never touched by it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from types import MappingProxyType
from typing import Any, Literal

from aara.world.base import UNITS

__all__ = [
    "DEFAULT_PRESET",
    "TUTOR_PRESETS",
    "RewardPolicy",
    "TutorPreset",
    "preset_lines",
    "tutor_preset",
]

#: ``RewardPolicy.reward_when``'s choices.
REWARD_WHEN = ("start", "arrived")
#: ``RewardPolicy.in_refractory``'s choices.
IN_REFRACTORY = ("pay", "drop")
#: ``RewardPolicy.unprompted``'s choices.
UNPROMPTED = ("off", "first-visit", "every-trial")
#: The units a tutor can reward, in order.
UNIT_NAMES: tuple[str, ...] = tuple(UNITS)


@dataclass(frozen=True)
class RewardPolicy:
    """When the scripted tutor gives a reward (+|n|).

    Parameters
    ----------
    reward_when : {"start", "arrived"}
        When a unit corrected in this occurrence of the situation, that then starts the
        appropriate reaction, is rewarded: ``"start"``, the moment it starts it;
        ``"arrived"``, once it has reached it (the arm settled at the posture, the hand
        finished opening or closing), or when the situation ends first, in the situation
        the reward was earned in. Either way the reward is dropped if the unit gives the
        reaction up before it is paid.
    in_refractory : {"pay", "drop"}
        A reward due within the refractory time of the unit's last NP: ``"pay"``, given
        when that time ends if the unit still shows the reaction; ``"drop"``, never given.
    rewarded : tuple of str
        The units that may be rewarded after a correction (of ``arm``, ``hand``; empty:
        no unit is).
    unprompted : {"off", "first-visit", "every-trial"}
        A reward for a unit already settled on the appropriate reaction, uncorrected, in
        the first phase of a trial (before the trial's task has progressed), once per
        unit and trial: ``"off"``, never; ``"first-visit"``, in the first trial of an
        environment's first visit only; ``"every-trial"``, in every trial.

    Raises
    ------
    ValueError
        A choice not among the field's, naming the field.
    """

    reward_when: Literal["start", "arrived"] = "start"
    in_refractory: Literal["pay", "drop"] = "pay"
    rewarded: tuple[str, ...] = UNIT_NAMES
    unprompted: Literal["off", "first-visit", "every-trial"] = "off"

    def __post_init__(self) -> None:
        for name, choices in (
            ("reward_when", REWARD_WHEN),
            ("in_refractory", IN_REFRACTORY),
            ("unprompted", UNPROMPTED),
        ):
            value = getattr(self, name)
            if not isinstance(value, str) or value not in choices:
                raise ValueError(
                    f"RewardPolicy.{name} must be one of {', '.join(choices)}, got {value!r}"
                )
        rewarded = self.rewarded
        if isinstance(rewarded, str) or not isinstance(rewarded, tuple | list):
            raise ValueError(
                f"RewardPolicy.rewarded must be a tuple of units of {UNIT_NAMES}, got {rewarded!r}"
            )
        bad = [u for u in rewarded if u not in UNIT_NAMES]
        if bad or len(set(rewarded)) != len(rewarded):
            raise ValueError(
                f"RewardPolicy.rewarded must name units of {UNIT_NAMES}, each once, "
                f"got {rewarded!r}"
            )
        object.__setattr__(self, "rewarded", tuple(u for u in UNIT_NAMES if u in rewarded))

    def to_dict(self) -> dict[str, Any]:
        """The policy as JSON data (what ``config.json`` records)."""
        d = asdict(self)
        d["rewarded"] = list(self.rewarded)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RewardPolicy:
        """The policy of :meth:`to_dict`.

        Raises
        ------
        ValueError
            Not a dict, an unknown field, or a bad value (naming the field).
        """
        if not isinstance(data, dict):
            raise ValueError(f"a RewardPolicy must be a dict, got {type(data).__name__}")
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"RewardPolicy has no field {unknown[0]!r}")
        data = dict(data)
        if isinstance(data.get("rewarded"), list):
            data["rewarded"] = tuple(data["rewarded"])
        return cls(**data)


@dataclass(frozen=True)
class TutorPreset:
    """A named reward policy, with what it is and where each choice comes from.

    Attributes
    ----------
    name : str
    summary : str
        A short line, for ``--help`` (docs/design.md §4 has the whole of it).
    policy : RewardPolicy
    sources : dict
        ``{field: the sentence or reason behind the choice}``.
    """

    name: str
    summary: str
    policy: RewardPolicy
    sources: dict[str, str] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        """What ``config.json`` records of it: ``{"preset": name, "policy": {...}}``."""
        return {"preset": self.name, "policy": self.policy.to_dict()}


_TODAY = {
    "reward_when": "a reward that waited for settling is never given when the right "
    "reaction ends the situation (a closing hand turns 'over the ball' into 'holding it')",
    "in_refractory": "a learner that reacts on the very next time-step (TAMER, Ashby's "
    "systems) would otherwise never be rewarded",
    "rewarded": "every unit, once corrected: the paper states no rule for rewards",
    "unprompted": "the paper's rewards after t = 8 all follow corrections",
}

_PRESETS = (
    TutorPreset(
        "at-start",
        "reward a corrected unit as it starts",
        RewardPolicy(),
        _TODAY,
    ),
    TutorPreset(
        "at-start-drop",
        "at-start, rewards in refractory dropped",
        RewardPolicy(in_refractory="drop"),
        {**_TODAY, "in_refractory": "the tutor before rewards were owed: never given"},
    ),
    TutorPreset(
        "on-arrival",
        "reward a corrected unit once it arrives",
        RewardPolicy(reward_when="arrived"),
        {
            **_TODAY,
            "reward_when": "the lever of the study of issue 14: the arm's POS1 lesson moves "
            "onto the cells of 'hand over the ball', which a held ball's view lacks",
        },
    ),
    TutorPreset(
        "paper",
        "on arrival, arm only; hand rewarded at start",
        RewardPolicy(reward_when="arrived", rewarded=("arm",), unprompted="first-visit"),
        {
            "reward_when": "'The tutor continued to apply NPs to the arm-unit until the "
            "appropriate reaction-state was selected, and the open hand moved over the "
            "ball at time-step 91 ... At time-step 107 a positive NP was applied to the "
            "arm'; 'a series of negative NPs to ΞA until the arm reached the appropriate "
            "position above the ramp (cA = 2), where the ball was held in POS2. The "
            "arm-unit was then rewarded'",
            "in_refractory": "not described; a person who sees the arm arrive rewards it "
            "(as at-start)",
            "rewarded": "'The arm-unit was then rewarded and the hand was punished': the "
            "hand's closing on the ball and its opening over the ramp are not rewarded",
            "unprompted": "'Since the hand was already positioned appropriately for "
            "grasping the green ball, at time-step 8 the tutor rewarded the hand'; the "
            "second trial was NP-free ('on the second trial within each environment "
            "behaviour was appropriate') and later visits had 'no NPs', so only the first "
            "trial of a first visit",
        },
    ),
)

#: The presets by name. The default is :data:`DEFAULT_PRESET`.
TUTOR_PRESETS: MappingProxyType[str, TutorPreset] = MappingProxyType({p.name: p for p in _PRESETS})
#: The preset that runs unless another is named (and that a record made before presets
#: existed, with no ``"preset"`` in its ``"tutor"``, ran).
DEFAULT_PRESET = "at-start"


def tutor_preset(name: str) -> TutorPreset:
    """The preset ``name`` of :data:`TUTOR_PRESETS`.

    Raises
    ------
    ValueError
        An unknown name (the message lists the presets).
    """
    try:
        return TUTOR_PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown tutor preset {name!r}; presets are {', '.join(TUTOR_PRESETS)}"
        ) from None


def preset_lines() -> str:
    """The presets, one line each (``NAME: summary``), for ``--help``."""
    return "; ".join(f"{p.name}: {p.summary}" for p in TUTOR_PRESETS.values())
