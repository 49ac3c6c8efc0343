"""Write the URDF of a planar n-link arm (see :func:`afcontrol.model.planar.planar_arm_urdf`).

Usage::

    python scripts/make_planar_urdf.py 3 urdf/three_link.urdf --length 0.6 --mass 1 --name three_link
"""

from __future__ import annotations

import argparse

from afcontrol.errors import AfcontrolError
from afcontrol.model.planar import export_urdf, planar_arm_urdf


def main(argv=None) -> int:
    """Parse the command line, generate the URDF, write it; return the exit code."""
    parser = argparse.ArgumentParser(prog="make_planar_urdf.py", description=__doc__.splitlines()[0])
    parser.add_argument("n", type=int, help="number of links (>= 1)")
    parser.add_argument("out", help="URDF file to write")
    parser.add_argument("--length", type=float, nargs="+", default=[1.0],
                        help="link length in m: one for all links, or n values (default 1)")
    parser.add_argument("--mass", type=float, nargs="+", default=[1.0],
                        help="link mass in kg: one for all links, or n values (default 1)")
    parser.add_argument("--name", default=None, help="robot name (default planar_<n>_link)")
    parser.add_argument("--distributed", action="store_true",
                        help="uniform cylinders instead of point masses at the tips")
    args = parser.parse_args(argv)
    try:
        xml = planar_arm_urdf(args.n, lengths=_one_or_all(args.length), masses=_one_or_all(args.mass),
                              name=args.name, point_masses=not args.distributed)
    except AfcontrolError as exc:
        parser.error(str(exc))  # one line on stderr, exit status 2
    print(export_urdf(xml, args.out))
    return 0


def _one_or_all(values: list[float]):
    """A single value applies to every link; several are per link."""
    return values[0] if len(values) == 1 else values


if __name__ == "__main__":
    raise SystemExit(main())
