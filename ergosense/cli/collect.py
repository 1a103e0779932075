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
    parser.add_argument("--factor", action="append", default=[], metavar="COLUMN",
                        help="a column of the rows to label and compare methods by, beside "
                             "the built-in study factors (repeatable)")
    args = parser.parse_args(argv)
    try:
        written = collect(args.sweep_dirs, args.out, figures=not args.no_figures,
                          factors=args.factor)
    except (OSError, ValueError) as err:  # a missing or unwritable folder, a bad table
        print(f"ergosense-collect: {err}", file=sys.stderr)
        return 2
    for name, path in written.items():
        print(f"{name}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
