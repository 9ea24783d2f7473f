"""The sha256 of every file of the bundles ``rtiflow encode`` writes for RealRTI items 3, 7 and 10.

A refactoring that must not change the output is checked by running this before and after and
comparing the two listings (``diff``): every method (ptm, lptm, hsh, rbf, bilinear, ycc) with its
default options, every 6th light held out, on each item, through the command line a user runs.

Run ``python benchmarks/bundle_digests.py -o digests.txt`` (a few minutes on a 2-core machine).
Set ``RTIFLOW_DATASETS`` if the data is not in ``../shared/datasets``.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATASETS = Path(os.environ.get("RTIFLOW_DATASETS", ROOT / ".." / "shared" / "datasets"))
ITEMS = (3, 7, 10)
METHODS = ("ptm", "lptm", "hsh", "rbf", "bilinear", "ycc")


def digests(folder: Path) -> list[str]:
    """Return ``"<sha256>  <relative path>"`` for every file below ``folder``, sorted by path."""
    lines = []
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        lines.append(f"{digest}  {path.relative_to(folder.parent)}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, help="write the listing here (default: stdout)")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated methods")
    args = parser.parse_args(argv)
    if not (DATASETS / "realrti").is_dir():
        print(f"no RealRTI data in {DATASETS / 'realrti'} (set RTIFLOW_DATASETS)", file=sys.stderr)
        return 2
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        for item in ITEMS:
            for method in args.methods.split(","):
                out = Path(tmp) / f"item{item}-{method}"
                command = [sys.executable, "-m", "flows", "encode", str(DATASETS / "realrti" / f"item{item}"),
                           "-o", str(out), "--method", method, "--holdout", "6"]
                subprocess.run(command, check=True, stdout=subprocess.DEVNULL, cwd=tmp)
                lines += digests(out)
                print(f"item{item} {method}: {len(list(out.iterdir()))} files", file=sys.stderr)
    text = "\n".join(lines) + "\n"
    if args.output:
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
