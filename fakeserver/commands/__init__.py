"""The ``fakeserver`` command line: one module per subcommand (``cli.SUBCOMMANDS``)."""
