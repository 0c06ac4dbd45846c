"""``python -m orchestrator`` is the same as the ``swdelay`` command."""

import sys

from orchestrator.cli import main

sys.exit(main())
