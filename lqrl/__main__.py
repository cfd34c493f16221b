"""``python -m lqrl`` runs the command line."""

import sys

from lqrl.cli import main

sys.exit(main())
