"""The learn stage's part of ``mindseye bench``: time per model and per 1,000 transitions on a
small real collection, and peak memory on a synthetic dataset and one four times larger."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from mindseye.config.pipeline import LoadedConfig, PipelineConfig

__all__ = ["bench_learn", "format_learn_bench"]


def _synthetic_dataset(root: Path, episodes: int, shape: tuple[int, int]) -> None:
    """A generic dataset (:mod:`mindseye.dataset.generic`) of a red blob that moves per action."""
    from mindseye.dataset.generic import GenericWriter, MapChannel

    h, w = shape
    rng = np.random.default_rng(0)
    size = max(2, w // 20)  # the blob's side, and its step per action

    def frame(c: int) -> np.ndarray:
        img = np.full((h, w, 3), 200, np.uint8)
        img[h // 2 : h // 2 + size, c : c + size] = (220, 20, 20)
        return img

    with GenericWriter(root, [MapChannel("blob", hue=(172, 8))], "raw") as out:
        for _ in range(episodes):
            col, step = int(rng.integers(size, w - 2 * size)), int(rng.choice([-size, 0, size]))
            out.add(frame(col), frame(col + step), str(step))


def _learn_synthetic(root: Path, cfg: PipelineConfig) -> tuple[float, float, int]:
    """In a fresh process: the imagery of a synthetic dataset; (CPU s, peak RSS MiB, transitions)."""
    from mindseye.dataset.reader import Dataset
    from mindseye.learn.imagery import make_imagery
    from mindseye.learn.transitions import generic_transitions
    from mindseye.runtime.peak_memory import peak_rss_mib

    t = time.process_time()
    c = cfg.learn
    tr, names = generic_transitions(Dataset(root), 0, c.map_width, c.map_height, c.imagery.moved_cells)
    make_imagery(len(names), tr.layout, c.imagery).fit(tr.before, tr.action, tr.after)
    return time.process_time() - t, peak_rss_mib(), len(tr)


def bench_learn(cfg: PipelineConfig, dataset: Path) -> dict[str, float]:
    """The learn stage on a small real ``dataset`` (an icub_tool folder): CPU seconds per model and
    per 1,000 transitions; and the peak memory of learning a synthetic dataset and one four times
    larger, each in a fresh process (the reader streams its episodes, but the transitions and the
    relative imagery hold every map: memory grows with them, by 2 x 8 bytes per map cell and transition)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from dataclasses import replace

    from mindseye.learn.stage import learn

    c, b = cfg.collect, cfg.bench
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        t = time.process_time()
        one = replace(cfg.learn, datasets=(dataset.name,), workers=1)
        cards = learn(LoadedConfig.in_code(PipelineConfig(seed=0, learn=one), dataset.parent)).cards[dataset.name]
        cpu = time.process_time() - t
        transitions = sum(card["metrics"]["train_transitions"] + card["metrics"]["imagery"]["transitions"] for card in cards)
        out.update(
            models=len(cards), s_per_model=cpu / max(1, len(cards)), s_per_1000_transitions=1000 * cpu / max(1, transitions)
        )
        shape = (c.icub_tool.image_height, c.icub_tool.image_width)
        for label, n in (("1x", b.learn_episodes), ("4x", 4 * b.learn_episodes)):
            _synthetic_dataset(Path(tmp) / label, n, shape)
            with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
                _, rss, _ = pool.submit(_learn_synthetic, Path(tmp) / label, cfg).result()
            out[f"peak_rss_mib_{label}"] = rss
    out["peak_ratio_4x_1x"] = out["peak_rss_mib_4x"] / out["peak_rss_mib_1x"]
    return out


def format_learn_bench(figures: dict[str, float]) -> str:
    if not figures:
        return ""
    f = figures
    return (
        f"\nlearn: {f['s_per_model']:.2f} CPU s per model ({f['models']:.0f} models), "
        f"{f['s_per_1000_transitions']:.2f} s per 1,000 transitions; "
        f"peak memory {f['peak_rss_mib_1x']:,.0f} MiB for a dataset, {f['peak_rss_mib_4x']:,.0f} MiB for one"
        f" four times larger ({f['peak_ratio_4x_1x']:.2f}x)"
    )
