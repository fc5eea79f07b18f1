"""Scenario files: JSON, or YAML by extension, with the fields of the outcome JSON's ``scenario`` block."""

from __future__ import annotations

import json
from pathlib import Path

from planners.errors import ValidationError
from planners.problem import Problem
from planners.serialization import problem_from_dict, problem_to_dict

#: the file endings read as scenario files
SUFFIXES = (".json", ".yaml", ".yml")


def is_scenario_file(name: str | Path) -> bool:
    return Path(name).suffix.lower() in SUFFIXES


def read_mapping(path: str | Path, what: str = "scenario"):
    """The data of a JSON or YAML file (by extension); unreadable or malformed files are a
    :class:`ValidationError` naming ``what`` (the file's kind: ``scenario``, ``stream``)."""
    path = Path(path)
    if not path.is_file():
        raise ValidationError(what, f"file not found: {path}")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValidationError(what, f"cannot read {path} ({exc})") from None
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            return yaml.safe_load(text)
        except yaml.YAMLError as exc:
            reason = " ".join(str(exc).split())
            raise ValidationError(what, f"{path} is not valid YAML ({reason})") from None
        except RecursionError:
            raise ValidationError(what, f"{path} is nested too deeply to be a {what}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValidationError(what, f"{path} is not valid JSON ({exc})") from None
    except RecursionError:
        raise ValidationError(what, f"{path} is nested too deeply to be a {what}") from None


def load(path: str | Path, allow_unknown_keys: bool = False) -> Problem:
    """Read a scenario file (JSON or YAML); an outcome JSON also works (its ``scenario`` block). An
    unknown key is an error naming it and the nearest known one, unless ``allow_unknown_keys``
    (:func:`planners.problem_from_dict`)."""
    path = Path(path)
    data = read_mapping(path, "scenario")
    if isinstance(data, dict) and isinstance(data.get("scenario"), dict):
        data = data["scenario"]  # an outcome JSON: its scenario block
    try:
        return problem_from_dict(data, allow_unknown_keys=allow_unknown_keys)
    except RecursionError:
        raise ValidationError("scenario", f"{path} is nested too deeply to be a scenario") from None


def save(problem: Problem, path: str | Path) -> Path:
    """Write ``problem`` as JSON or YAML (by extension)."""
    return write_data_file(problem_to_dict(problem), path)


def write_data_file(data: dict, path: str | Path) -> Path:
    """Write ``data`` to ``path`` as YAML (``.yaml``/``.yml``) or JSON, creating its folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        path.write_text(yaml.safe_dump(data, sort_keys=False))
    else:
        path.write_text(json.dumps(data, indent=1))
    return path
