#!/usr/bin/env python
"""RRTPI on dm_control's reacher arm: a thin script over the library.

    python scripts/run_reacher.py --controller mink --iterations 5 --samples 3000

Takes the options of ``rrtpi-mj run reacher`` (see ``--help``) and writes the same outputs.
"""

import sys

from rrtpi_mj.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", "reacher", *sys.argv[1:]], prog=sys.argv[0]))
