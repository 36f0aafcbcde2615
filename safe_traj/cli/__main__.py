"""``python -m safe_traj.cli ...``: the same as the ``safe-traj`` command."""

import sys

from safe_traj.cli import main

sys.exit(main())
