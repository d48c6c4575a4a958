"""``python -m magsticker``: the same command line as the ``magsticker`` script."""

import sys

from .cli.main import main

sys.exit(main())
