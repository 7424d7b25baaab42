"""The one exception type for bad input and refused operations.

Anything raised as :class:`ToonprepError` reaches the user as a single line
``toonprep: error: <message>`` with exit status 2. Any other exception is a bug.
"""


class ToonprepError(Exception):
    """Bad input or a refused operation; ``str(err)`` is the one-line message shown to the user."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`ToonprepError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise ToonprepError(message)
