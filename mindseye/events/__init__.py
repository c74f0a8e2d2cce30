"""Judgement: interesting events, outcomes and rewards as pure functions of what a rollout recorded.

A rollout records evidence (dmpbbo's ``perform_rollout -> cost_vars``); this package judges it
(``evaluate_rollout``), on the record held in memory during collection or on a logged episode read
back, with the same code and no simulator, so a dataset can be labelled again with other
thresholds by one call (:func:`relabel`). One module per scene: :mod:`mindseye.events.icub` (the
tool-use events and PI^BB's reward), :mod:`mindseye.events.fetch` (the sorting outcomes).
"""

from mindseye.events.fetch import (
    FetchJudgement,
    FetchPerception,
    fetch_outcome,
    judge_fetch,
    object_on_table,
    perceive_fetch,
)
from mindseye.events.icub import (
    FELT_DISTANCE_CAP,
    ICubJudgement,
    ICubRecord,
    ICubSceneInfo,
    Situation,
    TableArea,
    classify,
    icub_record,
    icub_scene_info,
    judge_icub,
    judgement_columns,
    observe,
    progress,
    relabel,
    toy_at_rest,
    toy_in_reach,
)

__all__ = [
    "FELT_DISTANCE_CAP",
    "FetchJudgement",
    "FetchPerception",
    "ICubJudgement",
    "ICubRecord",
    "ICubSceneInfo",
    "Situation",
    "TableArea",
    "classify",
    "fetch_outcome",
    "icub_record",
    "icub_scene_info",
    "judge_fetch",
    "judge_icub",
    "judgement_columns",
    "object_on_table",
    "observe",
    "perceive_fetch",
    "progress",
    "relabel",
    "toy_at_rest",
    "toy_in_reach",
]
