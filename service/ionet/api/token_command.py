"""`ionet token`: print a token for one device, signed with IONET_AUTH_SECRET."""

from __future__ import annotations

import argparse

from pydantic import ValidationError

from ionet.api.auth import Scope, issue
from ionet.api.settings import Settings
from ionet.api.wire.protocol import DEVICE_ID_RULE, device_id_error
from ionet.cli_errors import CommandError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "token",
        help="print a signed token for one device",
        description="Print a token for DEVICE, signed with IONET_AUTH_SECRET (the server's). "
        "WebSocket clients pass it as ?token= or Authorization: Bearer, REST clients as the "
        "header.",
    )
    parser.add_argument("--device", required=True, help="the device id the token is bound to")
    parser.add_argument("--ttl", type=float, default=86400.0, help="lifetime [s]; a day is 86400")
    parser.add_argument(
        "--scope",
        default=",".join(Scope),
        help="comma-separated scopes",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    try:
        secret = Settings().auth_secret
    except ValidationError as err:
        e = err.errors()[0]
        name = f"IONET_{str(e['loc'][0]).upper()}" if e["loc"] else "a setting"
        hint = " (32+ characters)" if name == "IONET_AUTH_SECRET" else ""
        raise CommandError(f"{name} is invalid{hint}: {e['msg']}") from None
    if secret is None:
        raise CommandError("set IONET_AUTH_SECRET (32+ characters) first")
    if device_id_error(args.device) is not None:
        raise CommandError(f"--device must be {DEVICE_ID_RULE}")
    names = [s.strip() for s in args.scope.split(",") if s.strip()]
    unknown = sorted(set(names) - set(Scope))
    if unknown or not names:
        raise CommandError(f"--scope takes {','.join(Scope)}; got {args.scope!r}")
    if args.ttl <= 0:
        raise CommandError("--ttl must be positive")
    print(issue(secret.get_secret_value(), args.device, args.ttl, names))
    return 0
