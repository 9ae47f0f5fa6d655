"""``python -m gcs.cli``: the same as the ``fm2gcs`` command."""

import sys

from gcs.cli.main import main

sys.exit(main())
