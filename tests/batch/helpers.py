"""Running the batch makefiles from tests with this checkout's ferlctl."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / "shared" / "data" / "ferl"
if not DATA.is_dir():
    DATA = Path("/work/shared/data/ferl")


def env() -> dict[str, str]:
    e = {k: v for k, v in os.environ.items() if not k.startswith("MAKE") and k != "MFLAGS"}
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def tools() -> list[str]:
    return [f"FERLCTL={sys.executable} -m ferlctl", f"PYTHON={sys.executable}"]


def make(*args: str, check: bool = True, timeout: float = 900, extra_env: dict[str, str] | None = None) -> str:
    e = env()
    e.update(extra_env or {})
    p = subprocess.run(
        ["make", "--no-print-directory", *args, *tools()],
        cwd=REPO,
        env=e,
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout,
    )
    if check and p.returncode:
        raise AssertionError(f"make {' '.join(args)} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return p.stdout + p.stderr


def ferl_commands(output: str) -> list[str]:
    """The ferlctl stages a make run (or dry run) started, as 'stage -o OUTPUT' strings."""
    out = []
    for line in output.splitlines():
        if " -m ferlctl " not in line:
            continue
        words = line.split(" -m ferlctl ", 1)[1].split()
        target = words[words.index("-o") + 1] if "-o" in words else "?"
        out.append(f"{words[0]} {Path(target).parent.name}/{Path(target).name}")
    return out
