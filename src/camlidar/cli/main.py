"""The ``camlidar`` command: one module per subcommand, imported only when used."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

# name -> (module, one-line help). Each module has add_arguments(parser) and run(args) -> int.
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("camlidar.cli.simulate", "simulate a dataset with exact ground truth"),
    "index": ("camlidar.cli.index", "write a dataset.yaml over your own clouds and images"),
    "calibrate": ("camlidar.cli.calibrate", "run a calibration method on a dataset"),
    "evaluate": ("camlidar.cli.evaluate", "compare a result with the ground truth"),
    "overlay": ("camlidar.cli.overlay", "draw laser points projected into the image"),
    "methods": ("camlidar.cli.methods", "list the registered methods"),
    "demo": ("camlidar.cli.demo", "simulate, calibrate with every method, print a table"),
    "export": ("camlidar.cli.export", "write a result as tf, tf2, URDF, Kalibr, KITTI or JSON"),
    "report": ("camlidar.cli.report", "write a self-contained HTML report of a result"),
}


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's contract for usage mistakes: one line, exit code 1.

    argparse itself prints the whole usage block and exits with 2; a script that checks
    for 1 (every other user mistake) would take a mistyped flag for a crash.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(1, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    """The top-level parser; only the chosen subcommand's module is imported."""
    from camlidar import __version__

    parser = _Parser(
        prog="camlidar",
        description="Extrinsic calibration between cameras and laser range sensors.",
    )
    parser.add_argument("--version", action="version", version=f"camlidar {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    chosen = next((a for a in argv if a in COMMANDS), None)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; user mistakes give one line on stderr and exit code 1."""
    from camlidar.errors import CalibrationError

    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(args_list)
    args, extra = parser.parse_known_args(args_list)
    if extra:
        # Method options after the flags (``calibrate mi DATA -o r.yaml bins=32``, as the
        # usage line reads): argparse fills a positional list only where it first meets
        # it, and would call the rest unrecognised.
        if isinstance(getattr(args, "options", None), list) and all(
                "=" in a and not a.startswith("-") for a in extra):
            args.options = [*args.options, *extra]
        else:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if not args.command:
        parser.print_help()
        return 1
    module = importlib.import_module(COMMANDS[args.command][0])
    try:
        return int(module.run(args))
    except CalibrationError as exc:
        print(f"camlidar {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"camlidar {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"camlidar {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
