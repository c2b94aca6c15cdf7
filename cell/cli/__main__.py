"""`python -m cell.cli`: the `cell` command."""

import sys

from cell.cli import main

sys.exit(main())
