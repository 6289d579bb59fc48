"""``python -m rrtpi_mj`` is ``rrtpi-mj``."""

import sys

from rrtpi_mj.cli import main

sys.exit(main())
