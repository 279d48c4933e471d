"""The one exception type for user mistakes.

Library code raises :class:`UserError` for bad input (missing files, malformed JSON,
wrong config keys, impossible poses, ...). The CLI prints its message on one line and
exits non-zero, without a traceback.
"""


class UserError(Exception):
    """A mistake the user can fix; the message names the file, entry or key."""
