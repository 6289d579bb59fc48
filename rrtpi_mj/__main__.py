"""``python -m rrtpi_mj`` is ``rrtpi-mj``."""

import sys

from rrtpi_mj.cli import main

if __name__ == "__main__":  # importing it (the API reference does) runs nothing
    sys.exit(main())
