"""One module per subcommand: `setup(parser)` and `run(args, console) -> exit code`."""
