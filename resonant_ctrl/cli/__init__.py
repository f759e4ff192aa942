"""Command-line tools: the ``resonant-ctrl`` umbrella command and its subcommands."""
