"""Formation shapes from the command line: ``triangle``, ``triangle:D1,D2``, ``polygon:N,R``,
``block:N,S``, ``swarm:N,R`` (distances in metres) or ``offsets:FILE.csv`` (rows of forward, left,
up in metres in the leader's frame, ``#`` comments allowed)."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from gcs.files.input_file import MIB, check_input_file
from planner.errors import PlanningError
from planner.shapes import Shape, block, offsets_m, polygon, swarm, triangle

#: An offsets file's most bytes (a row a follower: a few dozen bytes each).
MAX_OFFSETS_BYTES = 1 * MIB
#: What ``--shape`` accepts, for help texts and errors.
SHAPE_HELP = ("triangle (the paper's: 2 followers 8 cells behind and to the side), triangle:D1,D2, polygon:SIDES,R, "
              "block:FOLLOWERS,SPACING, swarm:VEHICLES,R (metres) or offsets:FILE.csv (forward,left,up m per follower)")


def _numbers(spec: str, args: str, count: tuple[int, ...]) -> list[float]:
    try:
        vals = [float(x) for x in args.split(",")] if args else []
    except ValueError:
        raise PlanningError(f"shape {spec!r}: expected numbers after ':'") from None
    if not all(np.isfinite(vals)):
        raise PlanningError(f"shape {spec!r}: expected finite numbers after ':'")
    if len(vals) not in count:
        want = " or ".join(str(c) for c in count)
        raise PlanningError(f"shape {spec!r}: expected {want} numbers after ':', got {len(vals)}")
    return vals


def _whole(n: float):
    """``n`` as an int when it is whole (the shapes then check the count), else unchanged (they refuse it)."""
    return int(n) if n == int(n) else n


def parse_shape(spec: str, cell_m: float) -> Shape:
    """The shape ``spec`` names, distances in metres converted to cells of ``cell_m``."""
    from planner.scenarios import paper_shape

    kind, _, args = spec.strip().partition(":")
    kind = kind.lower()
    if kind == "triangle":
        if not args:
            return paper_shape(2)
        d1, d2 = _numbers(spec, args, (2,))
        return triangle(d1 / cell_m, d2 / cell_m)
    if kind == "polygon":
        n, r = _numbers(spec, args, (2,))
        return polygon(_whole(n), r / cell_m)
    if kind == "block":
        n, s = _numbers(spec, args, (2,))
        return block(_whole(n), s / cell_m)
    if kind == "swarm":
        n, r = _numbers(spec, args, (2,))
        return swarm(_whole(n), r / cell_m)
    if kind == "offsets":
        if not args:
            raise PlanningError(f"shape {spec!r}: give a file, offsets:FILE.csv")
        try:
            check_input_file(args, MAX_OFFSETS_BYTES, "file of offsets")  # a FIFO would hang the planner, /dev/zero fill it
            rows = np.loadtxt(FsPath(args), delimiter=",", comments="#", ndmin=2)
        except (OSError, ValueError) as e:
            raise PlanningError(f"cannot read offsets {args}: {e}") from None
        return offsets_m(rows, cell_m)
    raise PlanningError(f"unknown shape {spec!r}: choose {SHAPE_HELP}")
