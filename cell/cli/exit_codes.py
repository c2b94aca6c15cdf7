"""The exit codes of every `cell` subcommand."""

EXIT_OK = 0
EXIT_FAULT = 1  # the cell stopped on a fault, or a bench run crashed
EXIT_USAGE = 2  # a bad config, argument or input
