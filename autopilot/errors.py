"""User errors: bad input from a file, an argument or a peer; the CLI prints them on one line, exit 2."""


class UserError(ValueError):
    """Input the user can fix; ``str(exc)`` is one line naming the file, key or argument."""
