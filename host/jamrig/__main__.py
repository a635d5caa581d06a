"""`python -m jamrig` runs the command line."""

from jamrig.cli import main

raise SystemExit(main())
