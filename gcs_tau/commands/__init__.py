"""Sub-commands of the ``gcs-tau`` CLI, one module each.

Every module here defines ``NAME`` (the sub-command), ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int`` (the exit code). Heavy imports go
inside ``run`` so that ``gcs-tau --help`` stays fast. ``gcs_tau.cli`` discovers the
modules; adding a command is adding a file.
"""
