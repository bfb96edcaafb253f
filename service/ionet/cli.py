"""ionet: real-time inertial odometry. One command, one subcommand per job."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from ionet import __version__
from ionet.cli_errors import NEEDS_TRAIN_EXTRA, CommandError

# Imported lazily so `ionet serve` never loads torch and `ionet train` never loads the web stack;
# the line beside each is what the top-level help shows.
COMMANDS = {
    "serve": ("ionet.api.command", "run the streaming (WebSocket) and REST service"),
    "token": ("ionet.api.token_command", "print a signed access token for one device"),
    "replay": ("ionet.replay_command", "stream recordings to a running service, print poses"),
    "convert": ("ionet.convert.command", "turn OxIOD, ADVIO, RIDI, Sensor Logger files into CSV"),
    "bridge": ("ionet.bridge.command", "forward an Android SensorServer stream to the service"),
    "evaluate": ("ionet.evaluation.command", "score odometry methods against ground truth"),
    "train": ("ionet.training.command", "train an IONet model or the attachment classifier"),
    "crossval": ("ionet.training.crossval_command", "cross-validate by whole recording, vs PDR"),
    "export": ("ionet.training.export_command", "export trained runs into models/ (ONNX)"),
}


class Parser(argparse.ArgumentParser):
    """Usage mistakes as one line on stderr (what was wrong, where to read more), exit 2."""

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
            try:
                command = importlib.import_module(module)
            except ModuleNotFoundError as err:
                if err.name != "torch":
                    raise
                raise CommandError(NEEDS_TRAIN_EXTRA) from None
            command.register(sub)
        else:
            sub.add_parser(name, help=summary)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = build_parser(argv).parse_args(argv)
        return int(args.run(args) or 0)
    except CommandError as err:
        print(f"ionet {chosen_command(argv)}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
