"""`python -m neusis` runs the CLI."""

import sys

from .cli import main

sys.exit(main())
