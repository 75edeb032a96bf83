"""`python -m dronecoach.cli`: the dronecoach command line."""

import sys

from dronecoach.cli import main

sys.exit(main())
