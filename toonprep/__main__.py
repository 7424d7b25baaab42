"""``python -m toonprep`` runs the command line."""

from toonprep_cli.main import main

raise SystemExit(main())
