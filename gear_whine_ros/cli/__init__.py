"""The `gear-whine` command line: main (the subcommands), args (argument types),
bags (the bag subcommands)."""
