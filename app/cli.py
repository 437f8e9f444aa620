"""The `fabricdiffusion` command. Subcommands are thin: parse, call the library, report where the files went.
Bad input ends with one clear line on stderr and exit status 2, never a traceback."""

from __future__ import annotations

import argparse
import sys

from renderer.context import RendererError

from . import app_command, eval_command, export_command, extract_command, render_command, synth_command, train_command


class CommandError(Exception):
    """A message for the user; main() prints it without a traceback."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fabricdiffusion", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    app_command.add_parser(sub)
    render_command.add_parser(sub)
    synth_command.add_parser(sub)
    extract_command.add_parser(sub)
    eval_command.add_parser(sub)
    export_command.add_parser(sub)
    train_command.add_parser(sub)
    return parser


def _version() -> str:
    """The installed package's version (pyproject.toml), or the checkout's own when it is not installed."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("fabricdiffusion")
    except PackageNotFoundError:
        import re
        from pathlib import Path
        text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8")
        match = re.search(r'^version\s*=\s*"([^"]+)"', text, re.M)
        return match.group(1) if match else "unknown"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (CommandError, ValueError, FileNotFoundError, OSError, RendererError, MemoryError,
            RecursionError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__      # one line
        print(f"fabricdiffusion {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
