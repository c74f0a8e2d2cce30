"""The vocabulary every stage shares: scenes, phases, events, postures, actions, beliefs, outcomes.

Plain names only, no simulator: a Q-learner imports its action set from here, a scene imports the
posture names it must provide joint values for, and the dataset format checks its columns with them.
"""

from __future__ import annotations

from typing import Literal

__all__ = [
    "ACTIONS",
    "BELIEFS",
    "COLORS",
    "Color",
    "EVENTS",
    "FETCH_PHASES",
    "ICUB_PHASES",
    "INIT",
    "LABELS",
    "MOVE_ACTIONS",
    "MOVE_EVENTS",
    "NOT_APPLICABLE",
    "OUTCOMES",
    "POSTURES",
    "SCENES",
    "Scene",
    "SITUATIONS",
    "SIDES",
    "TOOL_BEHIND_TOY",
    "TOOL_FAR_FROM_TOY",
    "belief_after",
]

Scene = Literal["icub_tool", "fetch_sort"]
SCENES: tuple[Scene, ...] = ("icub_tool", "fetch_sort")  # experiment 1 (section 4) and 2 (section 5)

# --- experiment 1: the iCub tool-use scene ---------------------------------------------------
# Interesting events (section 3.3): the six HIP units. Pull and touch are the two every infant
# detects (section 4.6, hypothesis 1); the moves are named by compass direction on the table
# (north = away from the robot, west = to its left).
EVENTS: tuple[str, ...] = ("pull", "touch", "north", "south", "east", "west")
MOVE_EVENTS: tuple[str, ...] = ("north", "south", "east", "west")
# The labels of a rollout: an event, or nothing happened (none), or the toy left the table or
# the view (lost).
LABELS: tuple[str, ...] = (*EVENTS, "none", "lost")
# The four initial postures of section 4.2, by growing spatial gap between the tool tip and the toy.
POSTURES: tuple[str, ...] = ("tool_behind_toy", "small_gap", "large_gap", "larger_gap")
TOOL_BEHIND_TOY = "tool_behind_toy"  # the test situations of section 4.6
TOOL_FAR_FROM_TOY = "larger_gap"
# The test situations of section 4.6, by the name the results use, and the posture each starts from.
SITUATIONS: dict[str, str] = {"tool_behind_toy": TOOL_BEHIND_TOY, "tool_far_from_toy": TOOL_FAR_FROM_TOY}
ICUB_PHASES: tuple[str, ...] = ("babbling", "pibb", "experience")

# --- experiment 2: the Fetch object-classification scene -------------------------------------
# The eight basic actions of Table 1 and the beliefs of Table 2 (the last action; N/A after ML, MR).
ACTIONS: tuple[str, ...] = ("PC", "PL", "PR", "AC", "AL", "AR", "ML", "MR")
MOVE_ACTIONS: tuple[str, ...] = ("ML", "MR")
INIT = "Init"
NOT_APPLICABLE = "N/A"
BELIEFS: tuple[str, ...] = (INIT, "PC", "PL", "PR", "AC", "AL", "AR", NOT_APPLICABLE)
Color = Literal["red", "blue"]
COLORS: tuple[Color, ...] = ("red", "blue")  # the object-information units (section 5.2)
SIDES: tuple[str, ...] = ("left", "right")  # the users' goals: where an object of a colour belongs
# What an action did to the object, by its displacement on the table (mindseye.events.fetch_outcome):
# sideways to the left (+y) or right, forward (away from the robot, +x) or back, not moved, or off.
OUTCOMES: tuple[str, ...] = ("moved_left", "moved_right", "pushed_forward", "pushed_back", "not_moved", "knocked_off")
FETCH_PHASES: tuple[str, ...] = ("exhaustive", "random")


def belief_after(action: str) -> str:
    """The robot's state after ``action`` (Table 2): the action itself, or N/A after ML and MR."""
    if action not in ACTIONS:
        raise ValueError(f"action: expected one of {', '.join(ACTIONS)}, got {action!r}")
    return NOT_APPLICABLE if action in MOVE_ACTIONS else action
