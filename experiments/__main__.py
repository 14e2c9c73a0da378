"""``python -m experiments``: the ``swarmcontrol`` command."""

import sys

from experiments.cli import main

sys.exit(main())
