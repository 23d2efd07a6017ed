"""A POST of one photo to the HairNet service (`/reconstruct`), standard library only."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
import uuid


def reconstruct(
    url: str, photo: bytes, filename: str, strands: int, refine: bool, timeout: float = 120.0
) -> bytes:
    """The service's GLB answer (hair + bust, groom attributes) for one photo.

    url : the service's base URL, e.g. http://127.0.0.1:8000
    photo : JPEG or PNG bytes; strands : 1 … the service's maximum
    Raises RuntimeError with the service's own error message on a 4xx/5xx answer.
    """
    boundary = uuid.uuid4().hex
    fields = {
        "strands": str(strands),
        "format": "glb",
        "bust": "true",
        "refine": str(refine).lower(),
    }
    body = b""
    for name, value in fields.items():
        body += (
            f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n{value}\r\n'
        ).encode()
    kind = "image/png" if photo[:4] == b"\x89PNG" else "image/jpeg"
    body += (
        f'--{boundary}\r\nContent-Disposition: form-data; name="image"; filename="{filename}"\r\n'
        f"Content-Type: {kind}\r\n\r\n"
    ).encode()
    body += photo + f"\r\n--{boundary}--\r\n".encode()
    request = urllib.request.Request(
        url.rstrip("/") + "/reconstruct",
        data=body,
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
        method="POST",
    )
    try:
        with urllib.request.urlopen(request, timeout=timeout) as answer:
            return answer.read()
    except urllib.error.HTTPError as err:
        try:
            message = json.loads(err.read())["error"]["message"]
        except Exception:  # not the service's JSON error
            message = str(err)
        raise RuntimeError(f"HairNet service: {message}") from None
    except urllib.error.URLError as err:
        raise RuntimeError(f"HairNet service not reachable at {url}: {err.reason}") from None
