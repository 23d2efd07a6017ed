"""`usdchecker` for the tests: every validator of the UsdValidation framework on a layer.

usd-core's wheel ships pxr but no `usdchecker` executable; since OpenUSD 24.11
`usdchecker` is a front end to this same framework (`UsdValidationRegistry`, all
registered validators, run over the composed stage), so running them here is the check
`usdchecker FILE` makes, errors and warnings both counted (as `usdchecker --strict`).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

USDC_MAGIC = b"PXR-USDC"


def usdcheck(data: bytes | str | Path) -> list[str]:
    """Problems the validators find in a USD layer (bytes or a path); empty when it passes."""
    from pxr import Usd, UsdValidation

    with tempfile.TemporaryDirectory(prefix="usdcheck-") as tmp:
        if isinstance(data, bytes | bytearray):
            path = Path(tmp) / ("check.usdc" if data.startswith(USDC_MAGIC) else "check.usda")
            path.write_bytes(data)
        else:
            path = Path(data)
        stage = Usd.Stage.Open(str(path))
        if stage is None:
            return [f"{path.name}: stage does not open"]
        validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
        errors = UsdValidation.ValidationContext(validators).Validate(stage)
        problems = [
            f"{e.GetValidator().GetMetadata().name if e.GetValidator() else '?'}: "
            f"{e.GetErrorAsString()}"
            for e in errors
            if e.GetType() != UsdValidation.ValidationErrorType.None_
            and e.GetType() != UsdValidation.ValidationErrorType.Info
        ]
        del stage
    return problems
