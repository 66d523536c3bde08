"""``python -m xrobot``: the ``xrobot`` command."""

import sys

from xrobot.cli import main

sys.exit(main())
