"""One module per toonprep command; each defines NAME, SUMMARY, EXAMPLES, add_arguments(parser), run(args, ui)."""
