"""``python -m airspace`` is the ``airspace`` command."""

from airspace.cli import main

main()
