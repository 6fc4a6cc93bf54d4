"""The `cerebra` command line."""
