"""``python -m mpcteleop.cli``: the ``mpcteleop`` command."""

import sys

from .main import main

sys.exit(main())
