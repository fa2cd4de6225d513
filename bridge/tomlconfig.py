"""Reading a TOML file into a pydantic model with errors people can act on.

Every config and data file of the project goes through :func:`load_toml`, so
every one reports a problem the same way: the file, then one line per bad key
as ``[section.key] what was expected (got ...)``; unknown keys are errors, and
types are strict (``mass_kg = true`` or ``"30.48"`` is not a number).

Settings built in code (a controller's or the EKF's tuning) derive from
:class:`Settings`: the same pydantic validation at construction, frozen,
unknown fields refused, and a :class:`ConfigError` naming the class and the
field, so a configuration is validated in one idiom whether it comes from a
file or from a caller.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic_core import PydanticCustomError

from bridge.errors import ConfigError

__all__ = ["FileSection", "Settings", "format_validation_error", "key_error", "load_toml"]

_KEYED = "keyed"


def key_error(key: str, text: str) -> PydanticCustomError:
    """An error a whole-model check raises about one key (``faults.2.vehicle``), reported under that key.

    Pydantic files a model validator's error under the model itself; raised
    as this, the message says ``[faults.2.vehicle] text`` like a field's own
    error does, without the whole table as what came.
    """
    return PydanticCustomError(_KEYED, "[{key}] {text}", {"key": key, "text": text})


M = TypeVar("M", bound=BaseModel)

Finite = Annotated[float, Field(allow_inf_nan=False)]
"""A float field that refuses NaN and infinities (TOML and JSON both can spell them)."""


def _shown(value: Any, limit: int = 80) -> str:
    """A value as the message shows it: its repr, cut to ``limit`` characters (a whole table is not a hint)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def format_validation_error(path: Path | str, what: str, err: ValidationError) -> str:
    lines = [f"{path}: invalid {what}"]
    for e in err.errors():
        key = ".".join(str(part) for part in e["loc"]) or "<top level>"
        if e["type"] == "extra_forbidden":
            lines.append(f"  [{key}] unknown key: not part of the schema (typo?)")
            continue
        ctx = e.get("ctx") or {}
        if e["type"] == _KEYED and "key" in ctx:
            prefix = f"{key}." if e["loc"] else ""
            lines.append(f"  [{prefix}{ctx['key']}] {ctx['text']}")
            continue
        got = f" (got {_shown(e['input'])})" if e["type"] != "missing" else ""
        lines.append(f"  [{key}] {e['msg']}{got}")
    return "\n".join(lines)


def load_toml(path: Path, model: type[M], what: str, extra: dict[str, Any] | None = None) -> M:
    """Parse ``path`` and validate it as ``model``; ``extra`` adds fields the file may not set."""
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory; expected a {what} (a TOML file)") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text file in UTF-8 (byte {exc.start}); expected a {what} in TOML") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {what}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    for key in extra or {}:
        if key in raw:
            raise ConfigError(f"{path}: [{key}] unknown key: not part of the schema (typo?)")
    try:
        return model.model_validate({**raw, **(extra or {})})
    except ValidationError as exc:
        raise ConfigError(format_validation_error(path, what, exc)) from None


class FileSection(BaseModel):
    """The base of every section of a config file: frozen, unknown keys refused, types strict.

    Strict: a boolean is not a number and neither is a string (``mass_kg = true``,
    ``"30.48"``), an integer key takes no 2.0; an integer is still a fine float.
    A field that takes a name from the file (an enum) says ``Field(strict=False)``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)


class Settings(BaseModel):
    """Frozen, validated settings; a bad value is a :class:`ConfigError` that names the field.

    ``Settings(**fields)`` validates like a file section does (no infinities
    or NaN where a number is expected, bounds per field); ``load_toml`` reads
    the same class from a file.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, strict=True)

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ConfigError(format_validation_error(type(self).__name__, "settings", exc)) from None

    # pydantic calls a model's own __init__ when it validates it as part of another model (a
    # section of a file), which would nest one error message in another; marked as the base
    # __init__, nested settings are validated by pydantic directly and their errors name the
    # full key path ([ras_mpc.relax_rho]) in the file's one message.
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]
