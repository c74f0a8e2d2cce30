"""pipeline.yaml: one file for all three stages, with profiles and command-line overrides.

Layout of the file (every key is optional: an absent key keeps its default, the dataclasses'
value; ``pipeline.yaml`` in the repository lists them all)::

    default_profile: quick      # used when --profile is not given (optional)
    seed: 0
    data_dir: data              # relative to the config file
    collect: {...}              # mindseye.config.collect.CollectConfig
    learn: {...}                # mindseye.config.learn.LearnConfig
    evaluate: {...}             # mindseye.config.evaluate.EvaluateConfig
    bench: {...}                # BenchConfig
    profiles:                   # optional: partial trees merged over the base
      quick: {...}
      paper: {...}

Resolution order: the defaults, the base of the file, then the profile's tree (mappings merge key by
key, other values replace), then every ``--set dotted.key=value`` (the value is read as YAML). Unknown
keys are reported first, anywhere in the file; then the result is validated into
:class:`PipelineConfig`, and the first problem raises :class:`ConfigError` naming its dotted key.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from mindseye.config.collect import CollectConfig
from mindseye.config.evaluate import EvaluateConfig
from mindseye.config.learn import LearnConfig
from mindseye.config.params import ConfigError, check_known_keys, from_mapping, param, to_mapping
from mindseye.runtime.executor import ExecutorConfig

__all__ = ["BenchConfig", "DEFAULT_CONFIG", "LoadedConfig", "PipelineConfig", "load_pipeline", "parse_resolved"]


@dataclass(frozen=True)
class BenchConfig:
    """Sizes of ``mindseye bench`` (each figure is a median over ``repeats`` interleaved runs)."""

    repeats: int = param(5, ge=1)
    physics_steps: int = param(2000, ge=10)
    renders: int = param(30, ge=1)
    rollouts: int = param(10, ge=1)  # DMP babbling rollouts per measurement
    scaling_rollouts: int = param(30, ge=0)  # babbling budget per infant in the scaling runs (0: skip them)
    learn_episodes: int = param(200, ge=1)  # episodes of the smaller synthetic dataset of the learn memory figure


@dataclass(frozen=True)
class PipelineConfig:
    seed: int = param(0, ge=0)
    data_dir: str = "data"
    collect: CollectConfig = field(default_factory=CollectConfig)
    learn: LearnConfig = field(default_factory=LearnConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)  # where every stage's tasks run
    bench: BenchConfig = field(default_factory=BenchConfig)


DEFAULT_CONFIG = Path(__file__).with_name("pipeline.yaml")  # shipped in the package: every key, its default


@dataclass(frozen=True)
class LoadedConfig:
    config: PipelineConfig
    profile: str  # the profile merged over the base, "" if none
    source: Path
    base: Path | None = None  # what data_dir is relative to: the folder the file was named in (None: its own)

    @property
    def data_dir(self) -> Path:
        """``data_dir`` is relative to the config file's folder (the packaged default's: the working folder)."""
        return ((self.base or self.source.parent) / self.config.data_dir).resolve()

    @classmethod
    def in_code(cls, config: PipelineConfig, data_dir: str | Path) -> LoadedConfig:
        """A configuration built in code rather than read from a file, its outputs under ``data_dir``."""
        return cls(replace(config, data_dir=str(Path(data_dir).resolve())), "", Path("(built in code)"))

    def to_yaml(self) -> str:
        """The resolved configuration, as written beside every output."""
        source = "mindseye's own pipeline.yaml" if self.source == DEFAULT_CONFIG else self.source.name
        head = f"# resolved from {source}, profile {self.profile or '(none)'}\n"
        return head + yaml.safe_dump(to_mapping(self.config), sort_keys=False)


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else copy.deepcopy(v)
    return out


def _apply_override(tree: dict[str, Any], assignment: str) -> None:
    key, sep, text = assignment.partition("=")
    if not sep or not key:
        raise ConfigError("--set", f"expected dotted.key=value, got {assignment!r}")
    try:
        value = yaml.safe_load(text) if text else ""
    except yaml.YAMLError:
        value = text
    node = tree
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(key, f"{part} is not a section")
        node = child
    node[parts[-1]] = value


def load_pipeline(path: str | Path | None = None, profile: str | None = None, overrides: Sequence[str] = ()) -> LoadedConfig:
    """Read, merge and validate ``path`` (None: ``pipeline.yaml`` in the working folder if there is
    one, else the packaged :data:`DEFAULT_CONFIG`, its ``data_dir`` then relative to the working
    folder); raises :class:`ConfigError` (message ``file: key: problem``, or ``--set key: problem``
    for an override)."""
    base = None
    if path is None:
        path = Path("pipeline.yaml")
        if not path.is_file():
            path, base = DEFAULT_CONFIG, Path.cwd()
    source = Path(path)
    try:
        text = source.read_text()
    except OSError as exc:
        raise ConfigError("", f"{source}: cannot read config file ({exc.strerror})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ConfigError("", f"{source}: invalid YAML{where}") from None
    raw = {} if raw is None else raw
    if not isinstance(raw, dict):
        raise ConfigError("", f"{source}: expected a mapping at the top level")
    raw = dict(raw)
    profiles = raw.pop("profiles", None) or {}
    default = raw.pop("default_profile", None)
    try:
        check_known_keys(PipelineConfig, raw)
        if not isinstance(profiles, dict):
            raise ConfigError("profiles", "expected a mapping of profile names to settings")
        for name, tree in profiles.items():
            if tree is not None and not isinstance(tree, Mapping):
                raise ConfigError(f"profiles.{name}", f"expected a mapping, got {tree!r}")
            check_known_keys(PipelineConfig, tree or {}, f"profiles.{name}")
        if default is not None and not isinstance(default, str):
            raise ConfigError("default_profile", f"expected a profile's name, got {default!r}")
        chosen = profile or default
        if chosen is not None and chosen not in profiles:
            names = ", ".join(profiles) or "none defined"
            key = "profile" if profile else "default_profile"
            raise ConfigError(key, f"unknown profile {chosen!r} (expected one of: {names})")
        tree = _merge(raw, profiles[chosen] or {}) if chosen else raw
        config = from_mapping(PipelineConfig, tree)
    except ConfigError as exc:
        located = ConfigError("", f"{source}: {exc}")
        located.key = exc.key
        raise located from None
    if overrides:  # the file is valid: a problem from here on is the override's
        try:
            for assignment in overrides:
                _apply_override(tree, assignment)
            config = from_mapping(PipelineConfig, tree)
        except ConfigError as exc:
            located = ConfigError("", f"--set {exc}" if not str(exc).startswith("--set") else str(exc))
            located.key = exc.key
            raise located from None
    # data_dir is relative to the folder the file was named in: a symlinked pipeline.yaml (the
    # repository root's points into the package) keeps its data beside the link, not its target.
    base = base or Path(os.path.abspath(source)).parent
    return LoadedConfig(config, chosen or "", source.resolve(), base)


def parse_resolved(text: str, source: str = "config.yaml") -> PipelineConfig:
    """The :class:`PipelineConfig` of a resolved configuration (the ``config.yaml`` beside a dataset).

    Only what produced the data is read, strictly: ``seed``, ``data_dir`` and ``collect``. The
    other sections (learn, evaluate, bench) are the later stages' own, which may have changed since
    the collection; they take their defaults here.
    """
    try:
        tree = yaml.safe_load(text) or {}
        if not isinstance(tree, dict):
            raise ConfigError("", "expected a mapping")
        return from_mapping(PipelineConfig, {k: v for k, v in tree.items() if k in ("seed", "data_dir", "collect")})
    except yaml.YAMLError:
        raise ConfigError("", f"{source}: invalid YAML") from None
    except ConfigError as exc:
        raise ConfigError("", f"{source}: {exc}") from None
