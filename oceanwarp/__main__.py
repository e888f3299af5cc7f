"""`python -m oceanwarp`."""

from oceanwarp.cli import entry

entry()
