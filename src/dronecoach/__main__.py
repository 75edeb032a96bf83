"""`python -m dronecoach`: the dronecoach command line."""

import sys

from dronecoach.cli import main

sys.exit(main())
