"""Strict config loading: a dataclass from a YAML mapping, or one clear error.

dacite does the work (strict: unknown keys are errors; types are checked). What it lets
through on odd input (a list where a mapping belongs, a mapping where a list belongs) it
raises as ``AttributeError`` or ``ValueError`` from deep inside; here every failure
becomes one ``error`` whose message starts with where the data came from.
"""

from __future__ import annotations

from typing import Any, TypeVar

import dacite

T = TypeVar("T")


def strict_from_dict(cls: type[T], data: Any, origin: str, error: type[Exception] = ValueError) -> T:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise error(f"{origin}: expected a mapping, got {type(data).__name__}")
    try:
        return dacite.from_dict(cls, data, config=dacite.Config(strict=True, cast=[tuple]))
    except error:
        raise
    except dacite.UnexpectedDataError as exc:
        raise error(f"{origin}: unknown key(s): {', '.join(sorted(map(str, exc.keys)))}") from None
    except dacite.WrongTypeError as exc:
        raise error(f"{origin}: {exc.field_path}: wrong type ({exc.value!r})") from None
    except (dacite.DaciteError, TypeError, ValueError, AttributeError, KeyError, IndexError) as exc:
        raise error(f"{origin}: {exc}") from None
