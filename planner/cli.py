"""The ``planner`` command."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from planner.errors import PlannerError


def _demo(args) -> int:
    import planner as pl

    np.set_printoptions(precision=4, suppress=True)
    for arm in (pl.robots.armar7(), pl.robots.hoap2()):
        q = 0.5 * (arm.lower + arm.upper)
        print(f"{arm!r}: joints {arm.joint_names}")
        print(f"  lower [deg] {np.degrees(arm.lower)}")
        print(f"  upper [deg] {np.degrees(arm.upper)}")
        print(f"  q = mid-range {q}")
        print(f"  fk(q) =\n{arm.fk(q)}")
        print(f"  jacobian(q) =\n{arm.jacobian(q)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="planner", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="print the ARMAR and HOAP-2 arms with an FK/Jacobian example")
    demo.set_defaults(func=_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except PlannerError as exc:
        print(f"planner: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
