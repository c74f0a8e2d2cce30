"""What ``mindseye learn`` prints: each individual's metrics and the mean over individuals."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["format_learn", "greedy_results", "summarise"]


def _mean(values: list[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def greedy_results(card: dict[str, Any]) -> dict[str, bool]:
    """A card's greedy successes in imagination, "<variant> <cycles | converged> <start>" -> success."""
    return {
        f"{v} {k} {start}": bool(g["success"])
        for v, runs in card["metrics"]["greedy_in_imagination"].items()
        for k, starts in runs.items()
        for start, g in starts.items()
    }


def summarise(cards: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over individuals of the imagery scores; greedy successes in imagination per variant,
    training and start."""
    keys = sorted({k for c in cards for k, v in c["metrics"]["imagery"].items() if k.endswith(("_iou", "_no_change"))})
    out: dict[str, Any] = {k: _mean([c["metrics"]["imagery"].get(k) for c in cards]) for k in keys}
    greedy = [greedy_results(c) for c in cards]
    labels = sorted({k for g in greedy for k in g})
    out["greedy"] = {k: _mean([float(g[k]) for g in greedy if k in g]) for k in labels}
    out["held_out"] = int(sum(c["metrics"]["imagery"]["transitions"] for c in cards))
    out["moved"] = int(sum(c["metrics"]["imagery"]["moved"] for c in cards))
    return out


def _f(v: float | None) -> str:
    return "   -" if v is None else f"{v:.2f}"


def format_learn(results: dict[str, list[dict[str, Any]]]) -> str:
    lines = []
    for dataset, cards in results.items():
        if not cards:
            continue
        channels = [
            k[len("all_") : -len("_iou")] for k in cards[0]["metrics"]["imagery"] if k.startswith("all_") and k.endswith("_iou")
        ]
        moved = [k for k in cards[0]["metrics"]["imagery"] if k.startswith("moved_") and k.endswith("_iou")]
        head = " ".join(f"{'IoU ' + c:>10} {'no-chg':>7}" for c in channels)
        lines.append(f"learn {dataset}: {len(cards)} models")
        lines.append(f"{'model':<12} {'train':>6} {'held':>5} {head} {'moved IoU':>10} {'no-chg':>7}  greedy in imagination")
        for c in cards:
            m = c["metrics"]["imagery"]
            cols = " ".join(f"{_f(m.get(f'all_{ch}_iou')):>10} {_f(m.get(f'all_{ch}_no_change')):>7}" for ch in channels)
            mv = moved[0] if moved else ""
            greedy = ", ".join(f"{k} {'yes' if ok else 'no'}" for k, ok in greedy_results(c).items())
            lines.append(
                f"{c['name']:<12} {c['metrics']['train_transitions']:>6} {m['transitions']:>5} {cols} "
                f"{_f(m.get(mv)):>10} {_f(m.get(mv.replace('_iou', '_no_change'))):>7}  {greedy}"
            )
        s = summarise(cards)
        mean = " ".join(f"{_f(s.get(f'all_{ch}_iou')):>10} {_f(s.get(f'all_{ch}_no_change')):>7}" for ch in channels)
        mv = moved[0] if moved else ""
        greedy = ", ".join(f"{k} {v:.2f}" for k, v in s["greedy"].items() if v is not None)
        moved_cols = f"{_f(s.get(mv)):>10} {_f(s.get(mv.replace('_iou', '_no_change'))):>7}"
        lines.append(f"{'mean':<12} {'':>6} {s['held_out']:>5} {mean} {moved_cols}  {greedy}")
        lines.append("")
    return "\n".join(lines)
