"""The ``mindseye`` command: thin entry points that load the config and call one library function.

Exit codes: 0 success, 1 bad data (a missing, truncated or corrupt dataset), 2 bad configuration or
usage, 3 a stage that is not built yet.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from collect.params import ConfigError

__all__ = ["main"]

log = logging.getLogger("mindseye")

NOT_BUILT = {
    "learn": "the affordance (Hebbian), imagery (Kohonen) and Q-learning connections are not built yet",
    "evaluate": "the experiments, Rerun recordings and plots are not built yet",
}


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default="pipeline.yaml", metavar="PATH", help="pipeline configuration (default: %(default)s)")
    p.add_argument("--profile", metavar="NAME", help="profile of the config to use (default: its default_profile)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one dotted config key, e.g. --set collect.workers=1 (repeatable)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mindseye",
        description=(
            "Robots that learn action sequences by mental imagery: collect episodes in MuJoCo, learn offline, evaluate."
        ),
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    commands = {
        "collect": "explore in MuJoCo and log episodes to a dataset under data/",
        "learn": "train the affordance, imagery and Q connections from a dataset",
        "evaluate": "run the paper's experiments, write Rerun recordings and plots",
        "run": "collect, learn and evaluate in order",
        "inspect": "summarise a dataset: files, episodes, channels, counts, time span, outcomes",
        "bench": "measure our code next to bare MuJoCo and plain file writes, as ratios",
    }
    for name, text in commands.items():
        p = sub.add_parser(name, help=text, description=text)
        _common(p)
        if name == "inspect":
            p.add_argument("path", metavar="PATH", help="dataset folder (e.g. data/icub_tool)")
        if name == "bench":
            p.add_argument("--json", metavar="FILE", help="also write the figures to FILE as JSON")
    return parser


def _stage(name: str, loaded) -> int:
    if name == "collect":
        from collect.run import collect

        cfg = loaded.config
        for path in collect(cfg.collect, seed=cfg.seed, data_dir=loaded.data_dir, resolved_config=loaded.to_yaml()):
            print(f"collect: dataset written to {path}")
        return 0
    print(f"mindseye {name}: {NOT_BUILT[name]}.")
    return 3


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S", stream=sys.stderr)
    from collect.dataset import DatasetError
    from collect.sim import SimulationError
    from evaluate.config import load_pipeline

    try:
        if args.command == "inspect":  # reads only the dataset (which carries its own config.yaml)
            from collect.summary import summarize

            print(summarize(Path(args.path)))
            return 0
        loaded = load_pipeline(args.config, args.profile, args.overrides)
        if args.command == "bench":
            from evaluate.bench import format_ik, format_rows, format_scaling, run_bench

            rows, scaling, ik_ms = run_bench(loaded.config)
            print(format_rows(rows) + format_scaling(scaling) + format_ik(ik_ms))
            if args.json:
                Path(args.json).write_text(
                    json.dumps(
                        {
                            "rows": [
                                {"name": r.name, "unit": r.unit, "ours": r.ours, "bare": r.bare, "ratio": r.ratio} for r in rows
                            ],
                            "scaling": [{"infants": i, "workers": w, "seconds": t} for i, w, t in scaling],
                            "ik_ms": ik_ms,
                        },
                        indent=2,
                    )
                )
            return 0
        if args.command == "run":
            code = _stage("collect", loaded)
            for name in ("learn", "evaluate"):
                _stage(name, loaded)
            return code
        return _stage(args.command, loaded)
    except ConfigError as exc:
        print(f"mindseye: {exc}", file=sys.stderr)
        return 2
    except (DatasetError, SimulationError) as exc:
        print(f"mindseye: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mindseye: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
