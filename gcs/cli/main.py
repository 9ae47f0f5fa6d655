"""``fm2gcs``: the command line, a thin layer over the library.

Bad input ends in one line on stderr and exit status 2, never a traceback; an unexpected error is
logged with its traceback (into the run folder's ``run.log`` when a run is under way) and ends
with one line and exit status 1.
"""

from __future__ import annotations

import logging
import sys

from gcs.cli.commands import EXIT_INTERRUPTED
from gcs.cli.logs import setup_console
from gcs.cli.parser import EXIT_BAD_INPUT, build_parser
from gcs.errors import GcsError
from planner.errors import PlanningError

EXIT_FAILED = 1

logger = logging.getLogger("gcs.cli")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fm2gcs`` console script."""
    ap = build_parser(sys.argv[1:] if argv is None else argv)
    try:
        a = ap.parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed on one line
        return int(e.code or 0)
    setup_console(a.verbose - a.quiet, to_stderr=bool(getattr(a, "json", False)))  # --json: stdout is the JSON
    try:
        return a.func(a)
    except (PlanningError, GcsError) as e:
        print(f"fm2gcs: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("fm2gcs: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:  # a bug of ours: the traceback goes to the log, the user gets one line
        logger.debug("unexpected error", exc_info=True)
        print(f"fm2gcs: internal error: {type(e).__name__}: {e} (traceback in the run's log, or run with -v)",
              file=sys.stderr)
        if a.verbose:
            logger.exception("unexpected error")
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
