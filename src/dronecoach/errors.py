"""Errors that come from a user's input (config, map, audio, ...) rather than from a bug.

The CLI prints these as one clear message and exits non-zero; anything else is a bug and
keeps its traceback.
"""


class UserError(Exception):
    """A mistake in something the user gave us; the message says what and how to fix it."""
