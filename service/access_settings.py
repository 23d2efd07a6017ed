"""Who may call the service: API keys and CORS origins (part of `Settings`)."""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode

_ORIGIN = re.compile(r"^https?://[A-Za-z0-9.\-\[\]:]+(:\d{1,5})?$")


class AccessSettings(BaseSettings):
    """The access fields of `Settings` and their checks."""

    api_keys: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Comma-separated API keys; empty: no key needed. Probes stay open.",
    )
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Comma-separated origins allowed by CORS; empty (default): none.",
    )

    @field_validator("api_keys", "cors_origins", mode="before")
    @classmethod
    def _lists(cls, value: object) -> object:
        """Comma-separated environment strings → lists ("" → [])."""
        if isinstance(value, str):
            return [v.strip() for v in value.split(",") if v.strip()]
        return value

    @field_validator("api_keys")
    @classmethod
    def _keys(cls, keys: list[str]) -> list[str]:
        for key in keys:
            if len(key) < 16:
                raise ValueError("every API key must be at least 16 characters long")
            if not key.isascii() or not key.isprintable() or " " in key:
                raise ValueError("API keys must be printable ASCII without spaces")
        return keys

    @field_validator("cors_origins")
    @classmethod
    def _origins(cls, origins: list[str]) -> list[str]:
        for origin in origins:
            if origin == "*":
                continue
            if not _ORIGIN.match(origin):
                raise ValueError(
                    f"CORS origin {origin!r} is not scheme://host[:port] (no path, no slash)"
                )
        return origins

    @model_validator(mode="after")
    def _keys_with_origins(self) -> AccessSettings:
        if "*" in self.cors_origins and self.api_keys:
            raise ValueError(
                "cors_origins='*' with api_keys would let any web page spend a key: list origins"
            )
        return self
