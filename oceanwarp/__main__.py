"""`python -m oceanwarp`."""

import sys

from oceanwarp.cli import main

sys.exit(main())
