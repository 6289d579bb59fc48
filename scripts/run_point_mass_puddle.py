#!/usr/bin/env python
"""RRTPI on the MuJoCo point mass in the puddle world: a thin script over the library.

    python scripts/run_point_mass_puddle.py --preset paper --iterations 5 --samples 3000

Takes the options of ``rrtpi-mj run puddle`` (see ``--help``) and writes the same outputs.
"""

import sys

from rrtpi_mj.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", "puddle", *sys.argv[1:]], prog=sys.argv[0]))
