"""toonprep's command line (installed as the ``toonprep_cli`` package): parsing, messages, exit codes."""
