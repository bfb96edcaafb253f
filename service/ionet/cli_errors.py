"""What a command raises for a user's mistake: `ionet` prints it as one line and exits 1."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ionet.core.recording import Recording


class CommandError(Exception):
    """A mistake the user can fix; the message says what was wrong and what to do instead."""


# What a training command says where torch is not installed.
# ionet is installed from a checkout (it is on no package index), torch at the pinned CPU wheel.
NEEDS_TRAIN_EXTRA = "needs the train extra: pip install -e '.[train]' in the ionet checkout"


def refusal_hint(code: str) -> str:
    """What to do about a stream the service refused for its token (`ionet replay`, `ionet
    bridge`), after the refusal's own text; empty for other refusals."""
    if code in ("no_token", "bad_token", "token_expired"):
        return " (give --token or set IONET_TOKEN: `ionet token --device ID --scope stream`)"
    if code == "wrong_device":
        return " (a token is for one device: give its id as --device-id)"
    return ""


def read_recordings(path: Path) -> list[Recording]:
    """`find_recordings(path)`, with a missing path or an unreadable file as a CommandError."""
    from ionet.core.readers import find_recordings

    if not path.exists():
        raise CommandError(f"{path} does not exist; pass a recording or a folder of them")
    try:
        found = find_recordings(path)
    except (OSError, ValueError) as err:  # readers raise ValueError for malformed content
        raise CommandError(f"cannot read {path}: {err}") from None
    if not found:
        raise CommandError(f"no recordings under {path} (OxIOD, ADVIO, RIDI or CSV/JSON files)")
    return found
