"""User-facing errors: one clear message naming the file and the fix; the CLI exits 2 on them."""

from __future__ import annotations


class HomError(Exception):
    """A problem with the user's input (a hand description, a config, a command).

    The message is shown as is, on one line, by the CLI, which then exits with code 2.
    """
