"""Subcommands of the ``nao-gpdm`` command line (see :mod:`nao_gpdm.cli`)."""
