"""What every results file of the benchmark scripts starts with (stdlib only)."""

from __future__ import annotations

import datetime
import os
import subprocess
import sys


def run_facts(script: str) -> tuple[str, str, str]:
    """``(date UTC, short commit, the command)`` of this run of ``benchmarks/<script>``."""
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, check=False).stdout.strip()
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return date, commit, f"nice -n 5 python benchmarks/{script} " + " ".join(sys.argv[1:])


def load_text(before: tuple[float, ...], after: tuple[float, ...]) -> str:
    """The load averages (1/5/15 min) before and after, for the results' first line."""
    return (f"load average (1/5/15 min) before {'/'.join(f'{v:.2f}' for v in before)}, "
            f"after {'/'.join(f'{v:.2f}' for v in after)}")


def loadavg() -> tuple[float, ...]:
    return tuple(os.getloadavg())


def write_results(out: str, lines: list[str], payload: dict) -> None:
    """Print the Markdown ``lines`` and write them to ``OUT.md``, ``payload`` to ``OUT.json``."""
    import json

    text = "\n".join(lines) + "\n"
    print(text)
    with open(out + ".md", "w") as f:
        f.write(text)
    with open(out + ".json", "w") as f:
        json.dump(payload, f, indent=1)
