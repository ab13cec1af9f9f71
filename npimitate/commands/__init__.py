"""One module per ``npimitate`` subcommand (registered in ``npimitate.cli.COMMANDS``)."""
