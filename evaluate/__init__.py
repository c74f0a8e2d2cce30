"""mindseye evaluate: the paper's experiments, Rerun recordings, plots, and the ``mindseye`` CLI."""

from evaluate.config import PipelineConfig, load_pipeline

__all__ = ["PipelineConfig", "load_pipeline"]
