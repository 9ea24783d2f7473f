"""``python -m flows`` is the same as the ``rtiflow`` command."""

import sys

from flows.cli import main

sys.exit(main())
