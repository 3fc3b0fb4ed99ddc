"""``python -m sdmpc.cli`` is the ``sdmpc`` command."""
import sys

from .main import main

sys.exit(main())
