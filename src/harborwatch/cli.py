"""The ``harborwatch`` command.

    harborwatch scenarios                                   list the simulator presets
    harborwatch simulate SCENARIO [--seed N] [--frames N] [--out DIR] [--preview] [--coco] [--option K=V ...]
    harborwatch demo [--out DIR]                            simulate the default scenario (all-vs-all)
    harborwatch bench [NAME ...] [--quick]                  run benchmarks/run.py from the repo checkout

Each subcommand is one ``add_<name>(subparsers)`` function that registers its parser and sets
``func=<handler>``; a handler takes the parsed ``argparse.Namespace`` and returns an exit code.  Adding a
command (``run``, ``eval``, ``train``) means adding one such function and listing it in :data:`COMMANDS`.
Bad input exits with status 2 and a one-line ``harborwatch: error: ...`` message, never a traceback; an
unexpected failure exits 1 with a one-line ``internal error`` (``HARBORWATCH_DEBUG=1`` re-raises it).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path
from typing import Callable, Sequence

__all__ = ["main", "build_parser", "CliError", "COMMANDS"]

DEFAULT_SCENARIO = "all-vs-all"


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def _parse_option(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    key = key.strip().replace("-", "_")
    if not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    v: object = value
    for conv in (int, float):
        try:
            v = conv(value)
            break
        except ValueError:
            continue
    return key, v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


# ------------------------------------------------------------------------------------------- scenarios

def _cmd_scenarios(args: argparse.Namespace) -> int:
    from .sim import list_presets

    presets = list_presets()
    w = max(len(k) for k in presets)
    for name, desc in presets.items():
        print(f"{name:<{w}}  {desc}")
    return 0


def add_scenarios(sub) -> None:
    p = sub.add_parser("scenarios", help="list the simulator presets, one line each",
                       description="List the simulator presets (vessels pass through each other after first "
                                   "contact; truth records the first contact).")
    p.set_defaults(func=_cmd_scenarios)


# ------------------------------------------------------------------------------------------- simulate

def _simulate(scenario: str, out: Path, seed: int, frames: int | None, preview: bool, coco: bool,
              options: dict) -> Path:
    from .sim import simulate

    return simulate(scenario, out, seed=seed, frames=frames, preview=preview, coco=coco, **options)


def _cmd_simulate(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else Path("runs") / f"{args.scenario}-s{args.seed}"
    path = _simulate(args.scenario, out, args.seed, args.frames, args.preview, args.coco, dict(args.option or []))
    print(f"scenario written to {path}")
    for name in ("video.mp4", "truth/objects.csv", "truth/ttc.csv", "truth/gt.txt", "truth/instances.json",
                 "preview.png"):
        if (path / name).is_file():
            print(f"  {path / name}")
    return 0


def add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="render a scenario with exact truth into a folder",
                       description="Render a simulator preset (see `harborwatch scenarios`) and write "
                                   "scenario.json, video.mp4 and truth/ (objects.csv, ttc.csv, gt.txt).")
    p.add_argument("scenario", help="preset name, e.g. all-vs-all, static-1, angle-60, random")
    p.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    p.add_argument("--frames", type=_positive_int, default=None, help="frames to render (default: the preset's)")
    p.add_argument("--out", default=None, help="scenario folder (default runs/SCENARIO-sSEED)")
    p.add_argument("--preview", action="store_true", help="also write preview.png (a contact sheet)")
    p.add_argument("--coco", action="store_true", help="also write truth/instances.json (COCO segmentation)")
    p.add_argument("--option", "-o", action="append", type=_parse_option, metavar="KEY=VALUE",
                   help="preset option, repeatable (e.g. -o vessels=8 -o camera=flying -o width=640)")
    p.set_defaults(func=_cmd_simulate)


# ------------------------------------------------------------------------------------------- demo

def _cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    path = _simulate(DEFAULT_SCENARIO, out, 0, args.frames, True, False, {})
    print(f"demo scenario ({DEFAULT_SCENARIO}, seed 0) written to {path}")
    print(f"  video:   {path / 'video.mp4'}")
    print(f"  truth:   {path / 'truth'} (objects.csv, ttc.csv, gt.txt)")
    print(f"  preview: {path / 'preview.png'}")
    return 0


def add_demo(sub) -> None:
    p = sub.add_parser("demo", help=f"simulate the default scenario ({DEFAULT_SCENARIO}) with a preview",
                       description=f"Simulate the default scenario ({DEFAULT_SCENARIO}, seed 0): video, truth "
                                   "and a preview PNG in --out.")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--frames", type=_positive_int, default=None, help="frames to render (default: all)")
    p.set_defaults(func=_cmd_demo)


# ------------------------------------------------------------------------------------------- bench

def _repo_bench() -> Path | None:
    here = Path(__file__).resolve()
    for parent in [Path.cwd(), *here.parents]:
        cand = parent / "benchmarks" / "run.py"
        if cand.is_file():
            return cand
    return None


def _cmd_bench(args: argparse.Namespace) -> int:
    script = _repo_bench()
    if script is None:
        raise CliError("benchmarks/run.py not found: run `harborwatch bench` from a harborwatch repo checkout")
    cmd = [sys.executable, str(script), *args.names, *(["--quick"] if args.quick else [])]
    return subprocess.call(cmd)


def add_bench(sub) -> None:
    p = sub.add_parser("bench", help="run the benchmarks (benchmarks/run.py of the repo checkout)",
                       description="Run benchmarks/run.py from the repository checkout and print its table.")
    p.add_argument("names", nargs="*", help="benchmark names (bench_NAME.py); default all")
    p.add_argument("--quick", action="store_true", help="smaller problem sizes")
    p.set_defaults(func=_cmd_bench)


# ------------------------------------------------------------------------------------------- main

#: Subcommand registrars, in the order shown by --help.
COMMANDS: list[Callable] = [add_demo, add_simulate, add_scenarios, add_bench]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's default prints usage first)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="harborwatch", description="Time-to-collision warnings between vessels seen from a drone.")
    from . import __version__

    ap.add_argument("--version", action="version", version=f"harborwatch {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add in COMMANDS:
        add(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad input, 1 internal error, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("harborwatch: interrupted", file=sys.stderr)
        return 130
    except (CliError, ValueError, OSError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"harborwatch: error: {msg}", file=sys.stderr)
        return 2
    except ImportError as exc:
        print(f"harborwatch: error: a required module is missing ({exc})", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not bad input: still one line unless asked for the traceback
        if os.environ.get("HARBORWATCH_DEBUG"):
            raise
        msg = " ".join(str(exc).split())
        print(f"harborwatch: internal error: {type(exc).__name__}: {msg} (set HARBORWATCH_DEBUG=1 for the "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
