from toonprep_cli.main import main

raise SystemExit(main())
