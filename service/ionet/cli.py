"""ionet: real-time inertial odometry. One command, one subcommand per job."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any, NoReturn

from ionet import __version__
from ionet.cli_errors import NEEDS_TRAIN_EXTRA, CommandError

# Imported lazily so `ionet serve` never loads torch and `ionet train` never loads the web stack;
# the line beside each is what the top-level help shows. No module here imports torch at the
# top: every --help works without the train extra.
COMMANDS = {
    "serve": ("ionet.api.serve_command", "run the streaming (WebSocket) and REST service"),
    "token": ("ionet.api.token_command", "print a signed access token for one device"),
    "replay": ("ionet.replay_command", "stream recordings to a running service, print poses"),
    "convert": (
        "ionet.convert.convert_command",
        "turn OxIOD, ADVIO, RIDI, Sensor Logger files into CSV",
    ),
    "bridge": (
        "ionet.bridge.bridge_command",
        "forward an Android SensorServer stream to the service",
    ),
    "evaluate": (
        "ionet.evaluation.evaluate_command",
        "score odometry methods against ground truth",
    ),
    "train": ("ionet.training.train_command", "train an IONet model or the attachment classifier"),
    "crossval": ("ionet.training.crossval_command", "cross-validate by whole recording, vs PDR"),
    "export": ("ionet.training.export_command", "export trained runs into models/ (ONNX)"),
}


class DefaultsShown(argparse.ArgumentDefaultsHelpFormatter):
    """Each option's help ends with "(default: X)", unless it says its default in words (an
    unset one: "(default: stdout)") or has none worth saying (a flag, an empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        unset = action.default is None or action.default == [] or action.nargs == 0
        if "(default" in text or unset:
            return text
        return super()._get_help_string(action)

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        # Paragraphs of a description (a module docstring's) stay apart.
        fill = super()._fill_text
        return "\n\n".join(fill(p, width, indent) for p in text.split("\n\n"))


class Parser(argparse.ArgumentParser):
    """Usage mistakes as one line on stderr (what was wrong, where to read more), exit 2."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # Every command's parser is a Parser (add_subparsers makes its own class's).
        kwargs.setdefault("formatter_class", DefaultsShown)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def chosen_command(argv: list[str]) -> str | None:
    return next((a for a in argv if a in COMMANDS), None)


def build_parser(argv: list[str]) -> Parser:
    parser = Parser(
        prog="ionet",
        description=__doc__,
        epilog="`ionet COMMAND --help` shows each command's options.",
    )
    parser.add_argument("--version", action="version", version=f"ionet {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = chosen_command(argv)
    for name, (module, summary) in COMMANDS.items():
        if name == chosen:
            importlib.import_module(module).register(sub)
        else:
            sub.add_parser(name, help=summary)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = build_parser(argv).parse_args(argv)
        try:
            return int(args.run(args) or 0)
        except ModuleNotFoundError as err:  # what training commands import as they start
            if err.name != "torch":
                raise
            raise CommandError(NEEDS_TRAIN_EXTRA) from None
    except CommandError as err:
        print(f"ionet {chosen_command(argv)}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
