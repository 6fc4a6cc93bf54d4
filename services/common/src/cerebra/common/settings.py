"""Settings helpers: pydantic-settings from env and CLI flags, validated at start-up.

Every service defines a `BaseSettings` subclass; `load_settings` parses env +
argv and turns a validation error into one readable line per bad setting that
names the setting (flag and env name) and exits with status 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any, TypeVar

from pydantic import AliasChoices, ValidationError
from pydantic_settings import BaseSettings, CliSettingsSource

S = TypeVar("S", bound=BaseSettings)


def _env_name(cls: type[BaseSettings], field: str) -> str:
    info = cls.model_fields.get(field)
    alias = info.validation_alias if info is not None else None
    if isinstance(alias, str):
        return alias
    if isinstance(alias, AliasChoices):
        # By convention the env-style (upper-case) choice is the environment variable.
        names = [c for c in alias.choices if isinstance(c, str)]
        env_like = [c for c in names if c.isupper()]
        if env_like:
            return env_like[0]
    prefix = cls.model_config.get("env_prefix", "") or ""
    return f"{prefix}{field}".upper()


def format_validation_error(cls: type[BaseSettings], err: ValidationError) -> str:
    lines = [f"invalid settings for {cls.__name__}:"]
    for item in err.errors():
        field = ".".join(str(p) for p in item.get("loc", ()) if p != "__root__") or "?"
        flag = "--" + field.replace("_", "-")
        lines.append(f"  {field} ({flag} / env {_env_name(cls, field)}): {item.get('msg')}"
                     f" (got {item.get('input')!r})")
    return "\n".join(lines)


def load_settings[S: BaseSettings](cls: type[S], argv: Sequence[str] | None = None, prog: str | None = None) -> S:
    """Build settings from env, then CLI flags (flags win). Exit 2 with a clear message if invalid."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        cli: CliSettingsSource[Any] = CliSettingsSource(cls, cli_parse_args=args, cli_prog_name=prog, cli_kebab_case=True,
                                cli_implicit_flags=True)
        return cls(_cli_settings_source=cli(args=args))
    except ValidationError as err:
        print(format_validation_error(cls, err), file=sys.stderr)
        raise SystemExit(2) from None
