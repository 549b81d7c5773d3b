"""Pieces shared by the `armctl` command modules: errors, common options, output helpers."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any


class CliError(Exception):
    """A user-facing error: printed as one line, no traceback."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def add_arm_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--arm",
        default="paper4dof",
        metavar="NAME_OR_PATH",
        help="shipped arm name (see `armctl arms`) or path to an arm TOML file (default: paper4dof)",
    )


def add_json_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON instead of a table")


def print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2)
    sys.stdout.write("\n")


def load_arm_or_fail(name_or_path: str):
    """Load an arm, turning a config error into a one-line CLI error."""
    from ik_net.arm import ArmConfigError, load_arm

    try:
        return load_arm(name_or_path)
    except ArmConfigError as exc:
        raise CliError(str(exc)) from exc


def add_image_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--image", metavar="DIR",
        help="firmware image directory (`armctl build` output; default: the image for the arm's hash, "
        "shipped or in the cache)",
    )


def build_command(arm) -> str:
    """The exact command that makes an image for ``arm`` (ik_net.arm.Arm)."""
    return f"armctl build --arm {arm.source}"


def resolve_image(arm, image: str | None) -> Any:
    """The image directory for ``arm``: ``image`` if given (it must exist), else the shipped or
    cached image for the arm's hash; a CliError naming the build command when there is none."""
    from pathlib import Path

    from firmware_sim.images import find_image

    if image is not None:
        path = Path(image)
        if not (path / "manifest.json").is_file():
            raise CliError(f"--image {image}: not a firmware image directory (no manifest.json); "
                           f"make one with `{build_command(arm)} --out {image}`")
        return path
    found = find_image(arm.hash)
    if found is None:
        raise CliError(f"no firmware image for arm {arm.name!r} (hash {arm.hash}, from {arm.source}); "
                       f"make one with `{build_command(arm)}`")
    return found


def image_model_path(arm, model: str | None, image: str | None) -> Any:
    """The float model to run for ``arm``: ``--model``, else the model an `armctl build` image
    carries (``DIR/model.json``, the given image's or the cached one for the arm's hash), else
    the arm's shipped model (``ik_net/models/<arm name>.json``), else None (the package default,
    which the caller checks against the arm)."""
    from pathlib import Path

    from firmware_sim.images import find_image
    from ik_net.model import resolve_model_path

    if model is not None:
        return Path(model)
    path = Path(image) if image is not None else find_image(arm.hash)
    if image is not None and not (path / "model.json").is_file():
        raise CliError(f"--image {image}: no model.json (only `armctl build` images carry their model); "
                       "pass --model")
    if path is not None and (path / "model.json").is_file():
        return path / "model.json"
    shipped = resolve_model_path(None).parent / f"{arm.name}.json"
    return shipped if shipped.is_file() else None
# -- argparse value types: a bad number is a one-line usage error (exit 2), never a traceback --
def _number(text: str, kind: type, check: Any, what: str) -> Any:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} expected, not {text!r}") from None
    if kind is float and not math.isfinite(value) or not check(value):
        raise argparse.ArgumentTypeError(f"{what} expected, not {text!r}")
    return value


def finite_float(text: str) -> float:
    return _number(text, float, lambda v: True, "a finite number")


def positive_float(text: str) -> float:
    return _number(text, float, lambda v: v > 0, "a number > 0")


def nonneg_float(text: str) -> float:
    return _number(text, float, lambda v: v >= 0, "a number >= 0")


def positive_int(text: str) -> int:
    return _number(text, int, lambda v: v > 0, "an integer > 0")


def nonneg_int(text: str) -> int:
    return _number(text, int, lambda v: v >= 0, "an integer >= 0")
