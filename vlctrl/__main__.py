"""``python -m vlctrl``: the same as the ``vlctrl`` console script."""

import sys

from vlctrl.cli import main

sys.exit(main())
