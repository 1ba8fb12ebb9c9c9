"""Rewrite the absolute paths in committed training summaries to run-relative ones.

    python scripts/portable_paths.py [ROOT ...]        (default: docs/results)

A training run's ``summary.json`` written before ergn_rl named its paths relative to the run
directory holds ``"run_dir": "/abs/RUN"`` and ``"checkpoint": "/abs/RUN/checkpoints/final.pt"``;
this rewrites them to ``"."`` and ``"checkpoints/final.pt"``, as ``ergn_rl.train`` writes them
now. Only those two strings change (the file is edited as text, so every number keeps its
bytes); running it again changes nothing. Any other absolute path found in a text file under
ROOT is listed and the exit status is 1.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path, PurePosixPath

TEXT = (".json", ".csv", ".md", ".yaml", ".yml")
#: an absolute POSIX path inside a text value: "/x/y", not "a/b" or a URL's "//host"
ABSOLUTE = re.compile(r"""(?:^|["'\s,(|`=])(/[A-Za-z0-9_.~-]+(?:/[^\s"',)|`]*)?)""")


def run_relative(run_dir: str, path: str) -> str:
    """``path`` relative to ``run_dir`` when inside it, else its file name."""
    run, p = PurePosixPath(run_dir), PurePosixPath(path)
    return p.relative_to(run).as_posix() if p.is_relative_to(run) else p.name


def fix_summary(path: Path) -> bool:
    """Rewrite one summary's ``run_dir`` and ``checkpoint``; True when it changed."""
    text = path.read_text()
    data = json.loads(text)
    run_dir = data.get("run_dir")
    if not isinstance(run_dir, str) or not run_dir.startswith("/"):
        return False
    new = {"run_dir": "."}
    if isinstance(data.get("checkpoint"), str) and data["checkpoint"].startswith("/"):
        new["checkpoint"] = run_relative(run_dir, data["checkpoint"])
    for key, value in new.items():
        old = f'"{key}": {json.dumps(data[key])}'
        assert text.count(old) == 1, (path, key)
        text = text.replace(old, f'"{key}": {json.dumps(value)}')
    assert {k: v for k, v in json.loads(text).items() if k not in new} == \
        {k: v for k, v in data.items() if k not in new}, path  # nothing else changed
    path.write_text(text)
    return True


def absolute_paths(root: Path) -> list[str]:
    """``FILE: PATH`` for every absolute path in the text files under ``root``."""
    found = []
    for path in sorted(p for p in root.rglob("*") if p.suffix in TEXT and p.is_file()):
        for match in ABSOLUTE.finditer(path.read_text(errors="replace")):
            found.append(f"{path}: {match.group(1)}")
    return found


def main(argv: list[str]) -> int:
    roots = [Path(a) for a in argv] or [Path("docs/results")]
    changed = sum(fix_summary(p) for root in roots for p in sorted(root.rglob("summary.json")))
    print(f"{changed} summaries rewritten")
    left = [line for root in roots for line in absolute_paths(root)]
    for line in left:
        print(f"absolute path left: {line}")
    return 1 if left else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
