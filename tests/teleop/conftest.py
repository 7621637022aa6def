"""Shared for the teleop tests: one Meshcat server on localhost per test module."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def meshcat():
    from hom.teleop.viz import start_meshcat

    m = start_meshcat()
    yield m
    m.DeleteAddedControls()


def click(meshcat, name: str) -> None:
    """Press a Meshcat button as a browser would (a msgpack ``{type: button, name}``)."""
    def s(x: str) -> bytes:
        b = x.encode()
        return (bytes([0xA0 | len(b)]) if len(b) < 32 else bytes([0xD9, len(b)])) + b

    meshcat._InjectWebsocketMessage(b"\x82" + s("type") + s("button") + s("name") + s(name))
