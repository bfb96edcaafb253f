"""The shipped models load, evaluate and serve with torch unavailable (runtime never needs it)."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

from ionet.cli import COMMANDS, build_parser
from ionet.training.config import TrainConfig
from ionet.training.train_command import CONFIG_OPTIONS

# Any `import torch` now fails as it does where torch is not installed. (Not sys.modules["torch"] =
# None: scipy takes a present key for an imported torch.)
BLOCK_TORCH = """
import sys
class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "torch":
            raise ModuleNotFoundError("No module named 'torch'", name="torch")
sys.meta_path.insert(0, _NoTorch())
"""


def run_blocked(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", BLOCK_TORCH + code],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, **env},
    )


def test_torch_is_really_blocked() -> None:
    assert run_blocked("import torch").returncode != 0


def test_models_evaluate_without_torch() -> None:
    out = run_blocked(
        "from ionet.core.baselines.ionet_method import ionet\n"
        "from ionet.core.metrics import compare, score\n"
        "from ionet.core.synthetic import synthesize\n"
        "rec = synthesize('handheld', duration_s=20.0, seed=1)\n"
        "s = score(compare(ionet(rec), rec.gt))\n"
        "print(round(s.ate, 3), s.duration_s)\n"
    )
    assert out.returncode == 0, out.stderr
    ate, duration = map(float, out.stdout.split())
    assert ate >= 0.0 and duration > 19.0


def test_service_imports_without_torch() -> None:
    out = run_blocked("import ionet.api.app, ionet.api.serve_command, ionet_client\nprint('ok')")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_rest_worker_runs_without_torch() -> None:
    # What a REST worker process does (it is spawned, so the blocker must be in this one).
    out = run_blocked(
        "from ionet.api.logs import log_config\n"
        "from ionet.api.jobs import process\n"
        "from ionet.api.settings import Settings\n"
        "process.init(None, None, 1, log_config(Settings()))\n"
        "rows = [[i / 100, 0, 0, 9.81, 0, 0, 0] for i in range(300)]\n"
        "body = ('{\"samples\": %s}' % rows).encode()\n"
        "answer = process.compute(body, 'application/json', {}, 1000, {})\n"
        "print(answer.poses)\n"
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "29"


def test_training_commands_without_torch_name_the_extra(tmp_path: Path) -> None:
    runs = str(tmp_path / "runs")
    commands = (["train", "--out", runs], ["crossval", "--out", runs], ["export", "--model", runs])
    for argv in commands:
        out = run_blocked(f"import sys\nfrom ionet.cli import main\nsys.exit(main({argv!r}))")
        assert out.returncode == 1, (argv, out.stderr)
        assert out.stderr.strip().splitlines() == [
            f"ionet {argv[0]}: error: needs the train extra: "
            "pip install -e '.[train]' in the ionet checkout"
        ]
    assert not (tmp_path / "runs").exists()


# Every command's --help, as `ionet COMMAND --help` prints it, one option's help a line.
ALL_HELP = """
import contextlib, io, json, sys
from ionet.cli import COMMANDS, main
helps = {}
for name in COMMANDS:
    text = io.StringIO()
    with contextlib.redirect_stdout(text), contextlib.suppress(SystemExit):
        main([name, "--help"])
    helps[name] = text.getvalue()
print(json.dumps(helps))
"""


def option_help(text: str) -> dict[str, str]:
    """Each option's entry in a --help (its first option string -> the entry, joined)."""
    entries: dict[str, str] = {}
    current = None
    for line in text.splitlines():
        if m := re.match(r"  (-[\w-]+)", line):
            current = m[1]
            entries[current] = line.strip()
        elif current is not None and line.startswith("   "):
            entries[current] += " " + line.strip()
        else:
            current = None
    return entries


def test_every_help_works_without_torch_and_shows_the_defaults() -> None:
    out = run_blocked(ALL_HELP, COLUMNS="1000", IONET_TOKEN="a-token-not-for-help")
    assert out.returncode == 0, out.stderr
    helps = json.loads(out.stdout)
    assert sorted(helps) == sorted(COMMANDS)
    for name, text in helps.items():
        assert text.startswith(f"usage: ionet {name}"), (name, text)
        assert "a-token-not-for-help" not in text, name
        (sub,) = [
            a for a in build_parser([name])._actions if isinstance(a, argparse._SubParsersAction)
        ]
        entries = option_help(text)
        for action in sub.choices[name]._actions:
            if action.default in (None, [], argparse.SUPPRESS) or action.nargs == 0:
                continue  # nothing to show: unset, an empty list, a flag
            entry = entries[action.option_strings[0]]
            assert "(default" in entry, (name, entry)
    # The training options say the config's own defaults.
    train = option_help(helps["train"])
    defaults = TrainConfig()
    for field in CONFIG_OPTIONS:
        entry = train["--" + field.replace("_", "-")]
        assert entry.endswith(f"(default: {getattr(defaults, field)})"), entry
    assert option_help(helps["crossval"])["--epochs"].endswith("(default: 15)")
