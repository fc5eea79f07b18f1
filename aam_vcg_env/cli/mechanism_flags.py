"""The mechanism flags of the ``aam-vcg`` commands, generated from :class:`planners.MechanismOptions`.

Every choice field (a ``Literal``) becomes ``--field-name`` with its values as the choices, and
``bounded_mixing`` becomes ``--unbounded-mixing``; a flag not given leaves the planner's default, so
a new option field appears on the command line without an edit here.
"""

from __future__ import annotations

import argparse
from dataclasses import fields
from typing import Any

from planners.options import MechanismOptions, choices

_DEFAULTS = {f.name: f.default for f in fields(MechanismOptions)}


def add_mechanism_flags(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """Add ``--unbounded-mixing`` and one ``--name`` per choice field of the options."""
    for name, allowed in choices().items():
        parser.add_argument(
            "--" + name.replace("_", "-"), default=None, choices=allowed, help=f"(default: {_DEFAULTS[name]})"
        )
    parser.add_argument("--unbounded-mixing", action="store_true", help="the paper's mu in [0, 1] (may be infeasible)")


def mechanism_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options of ``planners.run`` the flags gave (the planner's defaults for the rest)."""
    options: dict[str, Any] = {name: getattr(args, name) for name in choices() if getattr(args, name) is not None}
    if args.unbounded_mixing:
        options["bounded_mixing"] = False
    return options
