"""``python -m pps_bridge {node,emulate,medium,demo} ...``"""

import sys

from pps_bridge.cli import main

sys.exit(main())
