"""Typed, frozen configuration of every stage, read from pipeline.yaml (no simulator imported)."""

from mindseye.config.collect import CollectConfig, control_substeps
from mindseye.config.evaluate import EvaluateConfig
from mindseye.config.learn import LearnConfig
from mindseye.config.params import ConfigError, check_known_keys, from_mapping, param, to_mapping
from mindseye.config.pipeline import BenchConfig, LoadedConfig, PipelineConfig, load_pipeline, parse_resolved

__all__ = [
    "BenchConfig",
    "CollectConfig",
    "ConfigError",
    "EvaluateConfig",
    "LearnConfig",
    "LoadedConfig",
    "PipelineConfig",
    "check_known_keys",
    "control_substeps",
    "from_mapping",
    "load_pipeline",
    "param",
    "parse_resolved",
    "to_mapping",
]
