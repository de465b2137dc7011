"""Subcommands of the ``swimopt`` CLI, one module each (see :mod:`swimopt.cli`)."""
