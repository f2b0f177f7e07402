"""Sub-commands of the ``torus-mesh`` CLI, one module per group (see ``torus_core.cli``).

Command modules import only the standard library at module level (numpy, scipy and the stages
are imported inside the functions that run a command) so that building the parser, and so
``torus-mesh --version``, stays fast.
"""
from __future__ import annotations

import argparse


def deferred_help(base=argparse.HelpFormatter, **fills):
    """A help formatter class that replaces ``{name}`` in descriptions, epilogs and option help
    by ``fills[name]()``, called only when help is printed (e.g. a table that needs scipy)."""

    def fill(text):
        for name, make in fills.items():
            if text and "{" + name + "}" in text:
                text = text.replace("{" + name + "}", str(make()))
        return text

    class DeferredHelpFormatter(base):
        def _format_text(self, text):
            return super()._format_text(fill(text))

        def _expand_help(self, action):
            return fill(super()._expand_help(action))

    return DeferredHelpFormatter


def default_k():
    from ..pipeline import DEFAULT_K

    return DEFAULT_K
