"""``ergosense-collect SWEEP_DIR... --out DIR``: one table, paper tables and figures."""

from __future__ import annotations

import argparse
import sys

from ..report.collect import collect


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="ergosense-collect", description=__doc__)
    parser.add_argument("sweep_dirs", nargs="+", help="sweep or job folders (searched recursively)")
    parser.add_argument("--out", required=True, help="folder for the collected files")
    parser.add_argument("--no-figures", action="store_true", help="tables only")
    args = parser.parse_args(argv)
    try:
        written = collect(args.sweep_dirs, args.out, figures=not args.no_figures)
    except (FileNotFoundError, ValueError) as err:
        print(f"ergosense-collect: {err}", file=sys.stderr)
        return 2
    for name, path in written.items():
        print(f"{name}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
