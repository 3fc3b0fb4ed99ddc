"""``python -m sdmpc`` is the ``sdmpc`` command."""
import sys

from .cli import main

sys.exit(main())
