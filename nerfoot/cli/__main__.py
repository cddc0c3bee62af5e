"""`python -m nerfoot.cli`: the same as the `nerfoot` console script."""

import sys

from nerfoot.cli import main

sys.exit(main())
