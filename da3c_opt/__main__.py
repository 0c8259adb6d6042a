"""``python -m da3c_opt``: the ``da3c`` command."""

from da3c_opt.cli import entry

entry()
