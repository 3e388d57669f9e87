"""`python -m visavoid.cli`: the same as the `visavoid` command."""

from visavoid.cli import main

raise SystemExit(main())
