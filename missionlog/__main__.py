"""``python -m missionlog`` runs the CLI."""

import sys

from missionlog.cli import main

sys.exit(main())
