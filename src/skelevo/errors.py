"""Errors a person can cause, reported as one line and exit status 2 by the CLI."""


class ConfigError(ValueError):
    """Bad input: a config, skeleton or command-line value that cannot be used as given."""
