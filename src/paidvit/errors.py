"""The one exception type for user mistakes.

Library code raises :class:`UserError` for bad input (missing files, malformed JSON,
wrong config keys, impossible poses, ...). The CLI prints its message on one line and
exits non-zero, without a traceback.
"""


class UserError(Exception):
    """A mistake the user can fix; the message names the file, entry or key."""


def one_line(exc: UserError) -> str:
    """The message of ``exc`` as the one line the CLI prints.

    A :class:`UserError` raised in a ``DataLoader`` worker reaches the main process as
    ``UserError("Caught UserError in DataLoader worker process 0.\\nOriginal Traceback
    ...")``; its last line is the original message, which is what the user needs.
    """
    text = str(exc).strip()
    if "Original Traceback" in text:
        text = text.splitlines()[-1].split("UserError: ", 1)[-1]
    return text.replace("\n", " ")
