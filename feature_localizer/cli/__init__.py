"""The ``feature-localizer`` command line: thin subcommands over core, io and sim."""
