"""``python -m lqrl`` runs the command line."""

import sys

from lqrl.cli import main

if __name__ == "__main__":
    sys.exit(main())
