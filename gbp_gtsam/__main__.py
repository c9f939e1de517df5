"""``python -m gbp_gtsam``."""

import sys

from gbp_gtsam.cli import main

sys.exit(main())
