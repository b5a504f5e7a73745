"""``python -m spinaxis``: same as the ``spinaxis`` command."""

import sys

from .cli import main

sys.exit(main())
