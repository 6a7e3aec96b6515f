"""`python -m hopbot.cli`: the hopbot command line."""

import sys

from hopbot.cli import main

sys.exit(main())
