"""The shipped models load, evaluate and serve with torch unavailable (runtime never needs it)."""

from __future__ import annotations

import subprocess
import sys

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


def run_blocked(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", BLOCK_TORCH + code], capture_output=True, text=True, timeout=300
    )


def test_torch_is_really_blocked() -> None:
    assert run_blocked("import torch").returncode != 0


def test_models_evaluate_without_torch() -> None:
    out = run_blocked(
        "from ionet.core.ionet_method import ionet\n"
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
    out = run_blocked("import ionet.api.app, ionet.api.command, ionet_client\nprint('ok')")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_rest_worker_runs_without_torch() -> None:
    # What a REST worker process does (it is spawned, so the blocker must be in this one).
    out = run_blocked(
        "from ionet.api.rest import worker\n"
        "worker.init(None, None, 1)\n"
        "rows = [[i / 100, 0, 0, 9.81, 0, 0, 0] for i in range(300)]\n"
        "body = ('{\"samples\": %s}' % rows).encode()\n"
        "answer = worker.compute(body, 'application/json', {}, 1000, {})\n"
        "print(answer.poses)\n"
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "29"


def test_training_commands_without_torch_name_the_extra() -> None:
    for command in ("train --help", "crossval --out runs/x"):
        argv = ["ionet", *command.split()]
        out = run_blocked(f"import sys\nfrom ionet.cli import main\nsys.exit(main({argv[1:]!r}))")
        assert out.returncode == 1, (command, out.stderr)
        assert out.stderr.strip().splitlines() == [
            f"ionet {argv[1]}: error: needs the train extra: "
            "pip install -e '.[train]' in the ionet checkout"
        ]
