"""``python -m ftcstack``: the command line."""

import sys

from ftcstack.apps.cli import main

sys.exit(main())
