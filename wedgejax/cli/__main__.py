"""``python -m wedgejax.cli``: the ``wedgejax`` program."""

import sys

from .app import main

sys.exit(main())
