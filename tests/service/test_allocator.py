"""service.allocator: the malloc settings take on glibc (the service's platform)."""

from __future__ import annotations

import platform

import pytest

from service.allocator import keep_freed_memory


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
def test_glibc_accepts_the_settings():
    assert keep_freed_memory() is True
