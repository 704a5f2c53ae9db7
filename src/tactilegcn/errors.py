"""The base of every error a user can act on: its message names the file, run or field."""


class ProjectError(Exception):
    """An error with a message for the user (what is wrong, where, and what to do).

    The stage runner (:mod:`tactilegcn.runner`) prints it as one line and exits 1; anything else
    is a bug and keeps its traceback.
    """


class ConfigError(ProjectError, ValueError):
    """A configuration value is missing or has the wrong type or value."""
