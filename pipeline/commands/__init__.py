"""The command line's verbs, one module each: its parser and what it runs (``run(argv) ->
exit code``); :mod:`pipeline.cli` dispatches to them."""

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

DEFAULT_CHARGED_ANGLE_DEG = 25.0
