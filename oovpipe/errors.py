"""The one exception type that the CLI turns into a single clear error line."""


class UserError(Exception):
    """Bad input from the user: the message names the file, the problem and what to do."""
