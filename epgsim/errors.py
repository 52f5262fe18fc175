"""User-facing errors: the CLI prints them as one message and exits with status 2."""


class UserError(Exception):
    """Bad input from the user (a file, a field, an option): message names the file and field."""
