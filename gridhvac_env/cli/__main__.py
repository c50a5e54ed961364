"""`python -m gridhvac_env.cli` runs the `gridhvac` command line."""

import sys

from gridhvac_env.cli import main

sys.exit(main())
