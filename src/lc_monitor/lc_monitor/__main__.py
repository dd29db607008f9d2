"""``python -m lc_monitor``: the ``lcsim`` command line."""

import sys

from lc_monitor.app.cli import main

sys.exit(main())
