"""``python -m qarm_ctrl.campaign`` -- the ``qarm-ctrl campaign`` subcommand on its own."""

import sys

from qarm_ctrl.campaign.cli import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
