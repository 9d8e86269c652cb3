"""``python -m drake_flexloop.cli``: the ``drake-flexloop`` command."""

import sys

from drake_flexloop.cli import main

sys.exit(main())
