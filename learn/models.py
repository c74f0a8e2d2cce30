"""Model files: a model is ``data/<learn.models>/<dataset>/<name>/`` (``models`` by default) with ``weights.npz`` (plain arrays,
read with ``allow_pickle=False``) and ``card.json`` (the learn configuration, the dataset's format
version and index hash, the package version, the layout, the metrics). Written into a temporary
folder renamed when complete; read back refusing a model of another dataset, format or index.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mindseye.config.learn import LearnConfig
from mindseye.config.params import to_mapping
from mindseye.dataset.format import FORMAT_VERSION, INDEX_PATH, PRODUCERS
from mindseye.dataset.reader import Dataset
from mindseye.errors import DatasetError
from mindseye.learn.imagery import Imagery, imagery_from_arrays
from mindseye.learn.imagined_world import Layout
from mindseye.learn.train import Model

__all__ = [
    "index_hash",
    "load_model",
    "model_imagery",
    "model_names",
    "same_training",
    "up_to_date",
    "write_model",
]

# Learn settings that say which datasets a run learns and how many processes it uses, not what a
# model is: a model learned with other values of these is the same model.
_RUN_ONLY = ("datasets", "workers", "models")

# Learn settings added after models were learned without them: (section, key) -> the value that
# does what the code did before the key existed, so that those models are still this configuration's.
_ADDED: dict[tuple[str, str], Any] = {("imagery", "spread"): "axes"}


def same_training(card_config: dict[str, Any] | None, cfg: LearnConfig) -> bool:
    """Whether a model card's learn configuration trains the same model as ``cfg`` (every setting
    but which datasets a run learns and its worker count). A key of :data:`_ADDED` that the card
    lacks counts at the value that is what the code did before the key existed; any other key the
    card lacks, or holds at another value, makes it another configuration's (a setting whose default
    has changed since it was added is not the model it was)."""

    def settings(m: Mapping[str, Any]) -> str:
        return json.dumps({k: v for k, v in m.items() if k not in _RUN_ONLY}, sort_keys=True)

    if not isinstance(card_config, Mapping):
        return False
    card = {k: dict(v) if isinstance(v, Mapping) else v for k, v in card_config.items()}
    for (section, key), before in _ADDED.items():
        if isinstance(card.get(section), dict) and key not in card[section]:
            card[section][key] = before
    return settings(card) == settings(to_mapping(cfg))


def index_hash(root: Path) -> str:
    """SHA-256 of the dataset's ``index.parquet``: a model card names the exact data it came from."""
    return hashlib.sha256((Path(root) / INDEX_PATH).read_bytes()).hexdigest()


def write_model(
    out: Path, name: str, model: Model, card: dict[str, Any], *, dataset: str, index_sha256: str, cfg: LearnConfig
) -> dict[str, Any]:
    """Write ``out/name/`` (``weights.npz`` and ``card.json``) into a temporary folder, renamed when
    complete; returns the full card."""
    from mindseye import __version__

    folder = out / name
    tmp = folder.with_name(folder.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    # numpy's stubs match a **dict of arrays against the bool keyword (allow_pickle) too
    np.savez_compressed(tmp / "weights.npz", **model.arrays())  # type: ignore[arg-type]
    full = {
        "name": name,
        "dataset": dataset,
        "format_version": FORMAT_VERSION,
        "index_sha256": index_sha256,
        "package_version": __version__,
        "layout": {
            "channels": model.layout.channels,
            "height": model.layout.height,
            "width": model.layout.width,
            "extra": model.layout.n_extra,
            "blocks": list(model.layout.blocks),
        },
        "variants": {v: run.card() for v, run in model.runs.items()},
        "planning_seconds": {v: run.seconds for v, run in model.runs.items()},
        "config": to_mapping(cfg),
        **card,
        "metrics": model.metrics,
    }
    (tmp / "card.json").write_text(json.dumps(full, indent=2) + "\n")
    for path in tmp.iterdir():
        with open(path, "rb") as f:
            os.fsync(f.fileno())
    if folder.exists():
        shutil.rmtree(folder)
    tmp.rename(folder)
    return full


def load_model(folder: Path, dataset: Dataset) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A model's card and arrays, refused (:class:`DatasetError`) if its card names another dataset,
    format version or index than ``dataset``."""
    folder = Path(folder)
    try:
        card = json.loads((folder / "card.json").read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{folder}: unreadable model card ({exc})") from None
    if card.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{folder}: model of dataset format {card.get('format_version')}; this mindseye reads {FORMAT_VERSION}"
        )
    if card.get("dataset") != Path(dataset.root).name or card.get("index_sha256") != index_hash(dataset.root):
        raise DatasetError(f"{folder}: the model card names another dataset than {dataset.root} (its index differs)")
    with np.load(folder / "weights.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return card, arrays


def model_imagery(arrays: dict[str, np.ndarray], card: dict[str, Any], cfg: LearnConfig) -> Imagery:
    """The imagery of a model's arrays and card (its kind is the one it was trained with)."""
    lay = card["layout"]
    layout = Layout(lay["channels"], lay["height"], lay["width"], lay["extra"], tuple(lay["blocks"]))
    return imagery_from_arrays(
        {k[len("imagery_") :]: v for k, v in arrays.items() if k.startswith("imagery_")},
        len(arrays["allowed"]),
        layout,
        cfg.imagery,
    )


def model_names(ds: Dataset, individuals: list[int]) -> dict[int, list[str]]:
    """The models each task writes: an explored infant's derived infants, or a robot (the infants
    table is read once)."""
    if ds.scene != "icub_tool":
        return {i: [f"{PRODUCERS[ds.scene]}-{i:03d}"] for i in individuals}
    derived: dict[int, list[int]] = {}
    for r in ds.table("infants"):
        derived.setdefault(r["individual"], []).append(r["infant"])
    return {i: [f"infant-{k:03d}" for k in derived.get(i, [i])] for i in individuals}


def up_to_date(folder: Path, digest: str, cfg: LearnConfig) -> dict[str, Any] | None:
    """A model's card if it was written, complete, from this dataset's index with this config."""
    try:
        card = json.loads((folder / "card.json").read_text())
    except (OSError, ValueError):
        return None
    same = same_training(card.get("config"), cfg)
    fresh = card.get("index_sha256") == digest and card.get("format_version") == FORMAT_VERSION
    return card if same and fresh and (folder / "weights.npz").is_file() else None
