"""The ``mindseye`` command: thin entry points that load the config and call one library function.

Exit codes come from the exception tree (:mod:`mindseye.errors`): 0 done, 1 bad data (a missing,
truncated, corrupt or other-format dataset), 2 bad configuration or usage, 4 the simulation diverged
outside a rollout, 130 interrupted (143 for ``view`` ended by SIGTERM).

Our own datasets are named by NAME, a folder under the configuration's ``data_dir``; a foreign
folder (a LeRobot dataset to import, an export's destination) is a path.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mindseye.config.params import check_folder_names
from mindseye.errors import EXIT_INTERRUPTED, ConfigError, DatasetError, MindseyeError

if TYPE_CHECKING:
    from mindseye.config.pipeline import LoadedConfig

__all__ = ["main"]

log = logging.getLogger("mindseye")

STAGES = ("collect", "learn", "evaluate")


# what str.splitlines breaks a line at: a problem is printed on one line whatever text it quotes
_LINE_BREAKS = re.compile("[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


def _one_line(text: str) -> str:
    """``text`` with every line break escaped (a foreign file's text may hold one)."""
    return _LINE_BREAKS.sub(lambda m: repr(m.group(0))[1:-1], text)


def _verbosity(p: argparse.ArgumentParser) -> None:
    group = p.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="store_true", help="more detail: mindseye's debug lines, other libraries' info")
    group.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only: no progress lines or bars")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config",
        metavar="PATH",
        help="pipeline configuration (default: ./pipeline.yaml if there is one, else mindseye's own, data_dir ./data)",
    )
    p.add_argument("--profile", metavar="NAME", help="profile of the config to use (default: its default_profile, if any)")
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
    from mindseye import __version__

    parser.add_argument("--version", action="version", version=f"mindseye {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    commands = {
        "collect": "explore in MuJoCo and log episodes to a dataset under data/",
        "learn": "train the affordance, imagery and Q connections from a dataset",
        "evaluate": "run the paper's experiments, write Rerun recordings and plots",
        "run": "collect, learn and evaluate in order; stops at the first stage that fails",
        "inspect": "summarise a dataset: files, episodes, channels, counts, time span, outcomes",
        "view": "open an evaluate recording (.rrd, default: the latest) or a dataset's episodes in the Rerun viewer",
        "export": "write a dataset in another format: lerobot (LeRobot v3.0, PNG images)",
        "import": "bring a dataset from another format (lerobot: a LeRobot v3 folder) as a generic dataset under data/",
        "bench": "measure our code next to bare MuJoCo and plain file writes, as ratios",
        "config": "print the resolved configuration (a profile merged, --set applied): a pipeline.yaml to start from",
    }
    for name, text in commands.items():
        p = sub.add_parser(name, help=text, description=text)
        _verbosity(p)
        if name == "inspect":  # a dataset carries the configuration that produced it
            p.add_argument("path", metavar="PATH", help="dataset folder (e.g. data/icub_tool)")
            p.add_argument(
                "--check", action="store_true", help="verify every file instead (CRCs, episodes, index); exit 1 on problems"
            )
            continue
        if name == "export":
            p.add_argument("format", choices=["lerobot"], help="the format to write")
            p.add_argument("name", metavar="NAME", help="the dataset to read: data_dir/NAME (e.g. fetch_sort)")
            p.add_argument("out", metavar="OUT", help="the folder to write (must not exist, or be empty)")
            p.add_argument(
                "--fps", type=float, help="the declared frame rate, the step of timestamp (default: the dataset's own, or 10)"
            )
        if name == "import":
            p.add_argument("format", choices=["lerobot"], help="the format to read")
            p.add_argument("src", metavar="SRC", help="the LeRobot v3 dataset folder to read")
            p.add_argument("name", metavar="NAME", help="the dataset to write: data_dir/NAME")
            p.add_argument("--image", metavar="KEY", help="the camera feature (default: the first observation.images.*)")
            p.add_argument("--strict", action="store_true", help="stop at the first episode that cannot be read, writing nothing")
            p.add_argument("--action", metavar="COLUMN", help="a discrete frame column as the action (default: the task text)")
            p.add_argument(
                "--channel",
                dest="channels",
                action="append",
                default=[],
                metavar="NAME=LOW-HIGH[:SAT:VAL]",
                help="a map channel by its OpenCV hue band, repeatable (default: red 172-8, green 40-85, blue 100-130)",
            )
        if name == "view":
            p.add_argument(
                "target",
                nargs="?",
                metavar="RRD|DATASET",
                help="a recording, or a dataset folder (default: the newest recording)",
            )
            p.add_argument(
                "--episode", dest="episodes", action="append", type=int, default=[], help="a dataset's episode id (repeatable)"
            )
            p.add_argument(
                "--individual",
                type=int,
                help="a dataset's individual: an episode per phase and outcome, a skill's refinement, each action "
                "(default: the first)",
            )
            p.add_argument("--web", action="store_true", help="serve with Rerun's web viewer and print the URL to open")
            p.add_argument(
                "--port",
                type=int,
                default=9090,
                help="with --web: the viewer on port N, the recording on N + 1 (default: %(default)s)",
            )
        _common(p)
        if name == "config":
            p.add_argument("--keys", action="store_true", help="list every key instead: its type and range, and its value")
        if name == "bench":
            p.add_argument("--json", metavar="FILE", help="also write the figures to FILE as JSON")
            p.add_argument(
                "--ceiling",
                action="store_true",
                help="instead: the rollout rows with parts of our rollout switched off, part by part (what 0.90 takes)",
            )
            p.add_argument(
                "--encoding",
                action="store_true",
                help="instead: each chunk encoding (zstd at its levels, lz4, none) on logged rollouts: CPU time and bytes",
            )
        if name in ("learn", "evaluate", "run"):
            p.add_argument(
                "--strict",
                action="store_true",
                help="fail on the first unreadable file or model instead of going on with the rest",
            )
    return parser


def _dataset_path(loaded: LoadedConfig, name: str) -> Path:
    """``data_dir/name`` for a dataset NAME given on the command line; anything but a plain folder
    name (a path, ``..``) is refused before anything is read or written."""
    try:
        check_folder_names("NAME", name)
    except ValueError as exc:
        raise ConfigError("", str(exc)) from None
    return loaded.data_dir / name


def _stage(name: str, loaded: LoadedConfig, strict: bool = False) -> tuple[list[str], bool]:
    """Run one stage; returns the problems it went on past (the datasets or individuals it could not
    do) and whether it did anything."""
    if name == "collect":
        from mindseye.collect.stage import collect

        done = collect(loaded, strict=strict)
        for path in done:
            print(f"collect: dataset written to {path}")
        return [], True
    if name == "learn":
        from mindseye.learn.report import format_learn
        from mindseye.learn.stage import learn

        learned = learn(loaded, strict=strict)
        print(format_learn(learned.cards))
        print(f"learn: {learned.learned} models learned, {learned.kept} up to date and kept")
        return learned.problems, bool(learned.learned or learned.kept)
    if name == "evaluate":  # the last of STAGES
        from mindseye.evaluate.stage import evaluate

        result = evaluate(loaded, strict=strict)
        for line in result.lines:
            print(line)
        if result.report.is_file():
            print(f"evaluate: report {result.report}")
        if result.recording.is_file():
            print(f"evaluate: recording {result.recording} (open it with: mindseye view {result.recording})")
        return result.problems, result.report.is_file()
    raise ValueError(f"unknown stage {name!r}")


def _bench(loaded, json_path: str | None, *, ceiling: bool = False, encoding: bool = False) -> None:
    import dataclasses
    import tempfile

    from mindseye.collect.bench import bench_ceiling, bench_encoding, format_ceiling, format_encoding, run_bench, small_collection
    from mindseye.learn.bench import bench_learn, format_learn_bench

    cfg = loaded.config
    if ceiling or encoding:
        parts: dict[str, Any] = {}
        if ceiling:
            table = bench_ceiling(cfg, cfg.bench)
            print(format_ceiling(table))
            parts["ceiling"] = [
                {"variant": v, "rows": [dataclasses.asdict(r) | {"ratio": r.ratio} for r in rows]} for v, rows in table
            ]
        if encoding:
            figures = bench_encoding(cfg, cfg.bench)
            print(format_encoding(figures))
            parts["encoding"] = figures
        if json_path:
            Path(json_path).write_text(json.dumps(parts, indent=2))
        return
    report = run_bench(cfg)
    if cfg.bench.scaling_rollouts:
        with tempfile.TemporaryDirectory() as tmp:
            report = dataclasses.replace(report, learn=bench_learn(cfg, small_collection(cfg, cfg.bench, Path(tmp))))
    print(report.format() + format_learn_bench(report.learn))
    if json_path:
        Path(json_path).write_text(json.dumps(report.to_json(), indent=2))


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from mindseye import SUPPORTED_PLATFORM

    if not SUPPORTED_PLATFORM:
        print(
            f"mindseye: runs on Linux only (offscreen EGL rendering, fcntl file locks); this is {sys.platform}", file=sys.stderr
        )
        return 2
    # mindseye's own progress lines at INFO; other libraries' only from WARNING on (their INFO lines,
    # "No OpenGL_accelerate module loaded" and the like, say nothing to a user of this command)
    others = logging.INFO if args.verbose else logging.WARNING
    logging.basicConfig(level=others, format="%(asctime)s %(message)s", datefmt="%H:%M:%S", stream=sys.stderr)
    log.setLevel(logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO)
    from mindseye.config.pipeline import load_pipeline

    try:
        if args.command == "inspect" and args.check:
            from mindseye.dataset.check import check_dataset

            problems = check_dataset(Path(args.path))
            for line in problems:
                print(f"mindseye: {_one_line(line)}", file=sys.stderr)
            n = len(problems)
            print(f"{args.path}: {n} problem{'' if n == 1 else 's'}" if n else f"{args.path}: every file checked, no problem")
            return 1 if problems else 0
        if args.command == "inspect":  # reads only the dataset (which carries its own config.yaml)
            from mindseye.dataset.inspection import summarize

            print(summarize(Path(args.path)))
            return 0
        loaded = load_pipeline(args.config, args.profile, args.overrides)
        if args.command == "export":
            from mindseye.interop.lerobot_export import export_lerobot

            written = export_lerobot(_dataset_path(loaded, args.name), Path(args.out), args.fps)
            print(f"export: LeRobot dataset written to {written}")
            return 0
        if args.command == "import":
            from mindseye.interop.lerobot_import import DEFAULT_CHANNELS, import_lerobot, parse_channel

            try:
                channels = [parse_channel(c) for c in args.channels] or list(DEFAULT_CHANNELS)
            except ValueError as exc:
                raise ConfigError("--channel", str(exc)) from None
            src, dest = Path(args.src), _dataset_path(loaded, args.name)
            if not src.is_dir():
                raise DatasetError(f"{src}: no such folder (SRC is the LeRobot v3 dataset folder)")
            path, n, short, failed = import_lerobot(
                src, dest, image=args.image, action=args.action, channels=channels, strict=args.strict
            )
            print(
                f"import: {n} episodes written to {path}" + (f" ({short} with fewer than two frames left out)" if short else "")
            )
            for line in failed:
                print(f"mindseye: {_one_line(line)}", file=sys.stderr)
            if failed:
                print(
                    f"mindseye import: {len(failed)} episodes could not be read (above); the others were imported",
                    file=sys.stderr,
                )
            return 1 if failed else 0
        if args.command == "config":
            if args.keys:
                from mindseye.config.params import config_keys

                for key, takes, value in config_keys(loaded.config):
                    print(f"{key}: {takes} (here {json.dumps(value)})")
                return 0
            print(loaded.to_yaml(), end="")
            return 0
        if args.command == "view":
            from mindseye.evaluate.view import view

            return view(
                args.target, loaded.data_dir, episodes=args.episodes, individual=args.individual, web=args.web, port=args.port
            )
        if args.command == "bench":
            _bench(loaded, args.json, ceiling=args.ceiling, encoding=args.encoding)
            return 0
        strict = getattr(args, "strict", False)
        for name in STAGES if args.command == "run" else (args.command,):
            problems, done = _stage(name, loaded, strict)
            if problems:  # what was done is written; the run stops here
                for line in problems:
                    print(f"mindseye: {_one_line(line)}", file=sys.stderr)
                n = len(problems)
                rest = "the rest was done and written" if done else "nothing was done"
                print(f"mindseye {name}: {n} problem{'' if n == 1 else 's'} (above); {rest}", file=sys.stderr)
                return 1
        return 0
    except MindseyeError as exc:
        print(f"mindseye: {_one_line(str(exc))}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:  # a folder that cannot be made or written, a full disk: named, in one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"mindseye: {_one_line(f'{where}{exc.strerror or exc}')}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mindseye: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
