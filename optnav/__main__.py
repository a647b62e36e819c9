"""``python -m optnav`` runs the command line."""

import sys

from optnav.cli import main

sys.exit(main())
