"""``python -m magsticker.cli``: the same command line as the ``magsticker`` script."""

import sys

from .main import main

sys.exit(main())
