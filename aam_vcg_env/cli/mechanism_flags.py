"""The mechanism flags of the ``aam-vcg`` commands, generated from :class:`planners.MechanismOptions`.

Every choice field (a ``Literal``) becomes ``--field-name`` with its values as the choices, and
``bounded_mixing`` becomes ``--unbounded-mixing``, a field with a text form (:data:`PARSED`)
becomes ``--field-name TEXT``, and a yes/no field of :data:`SWITCHES` becomes the pair
``--field-name`` / ``--no-field-name`` (``inter_sample_safety``: ``--no-inter-sample-safety``, also
spelled ``--sampled-safety``, asks for the paper's sampled-only safety); a flag not given leaves
the planner's default, so a new choice field appears on the command line without an edit here.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import fields
from typing import Any

import planners
from planners.options import MechanismOptions, check_variants, choices

_DEFAULTS = {f.name: f.default for f in fields(MechanismOptions)}


def parse_orders(text: str) -> str | int:
    """``--stage1-orders``: ``guess``, ``all`` or an integer ``K``."""
    text = text.strip().lower()
    if text in ("guess", "all"):
        return text
    try:
        return int(text)
    except ValueError:
        raise planners.ValidationError(
            "stage1_orders", f'expected "guess", "all" or an integer, got {text!r}'
        ) from None


def parse_variants(text: str) -> list[str]:
    """``--variants``: a comma list such as ``P1,P4`` (case and spaces ignored, repeats dropped)."""
    return check_variants(v.strip().upper() for v in text.split(",") if v.strip())


#: option fields that are not a choice: ``field -> (how the flag's text is read, help)``
PARSED: dict[str, tuple[Callable[[str], Any], str]] = {
    "stage1_orders": (parse_orders, "candidate passing orders: guess, all or K"),
}


#: yes/no option fields: ``field -> (help, aliases of --no-field-name)``
SWITCHES: dict[str, tuple[str, tuple[str, ...]]] = {
    "inter_sample_safety": (
        "plan and check safety between the samples too; --no-inter-sample-safety (or --sampled-safety) "
        "is the paper's sampled-only safety",
        ("--sampled-safety",),
    ),
}


def add_mechanism_flags(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """Add one ``--name`` per choice field and per :data:`PARSED` field of the options, the
    ``--name`` / ``--no-name`` pair (and aliases) of each :data:`SWITCHES` field, and ``--unbounded-mixing``."""
    for name, allowed in choices().items():
        parser.add_argument(
            "--" + name.replace("_", "-"), default=None, choices=allowed, help=f"(default: {_DEFAULTS[name]})"
        )
    for name, (_, text) in PARSED.items():
        parser.add_argument("--" + name.replace("_", "-"), default=None, help=f"{text} (default: {_DEFAULTS[name]})")
    for name, (text, aliases) in SWITCHES.items():
        flag = "--" + name.replace("_", "-")
        parser.add_argument(
            flag,
            dest=name,
            default=None,
            action=argparse.BooleanOptionalAction,
            help=f"{text} (default: {_DEFAULTS[name]})",
        )
        for alias in aliases:
            parser.add_argument(
                alias, dest=name, action="store_false", default=None, help=f"the same as --no-{flag[2:]}"
            )
    parser.add_argument("--unbounded-mixing", action="store_true", help="the paper's mu in [0, 1] (may be infeasible)")


def mechanism_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options of ``planners.run`` the flags gave (the planner's defaults for the rest)."""
    options: dict[str, Any] = {name: getattr(args, name) for name in choices() if getattr(args, name) is not None}
    for name, (parse, _) in PARSED.items():
        if getattr(args, name) is not None:
            options[name] = parse(getattr(args, name))
    for name in SWITCHES:
        if getattr(args, name) is not None:
            options[name] = getattr(args, name)
    if args.unbounded_mixing:
        options["bounded_mixing"] = False
    return options
