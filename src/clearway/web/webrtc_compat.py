"""Two interoperability fixes for aiortc (the WebRTC stack under streamlit-webrtc).

Both were found by running the app and a real Chromium inside a network
namespace that has only ``lo`` up (how the browser test runs):

1. **No loopback ICE candidate.** ``aioice`` leaves ``127.0.0.1`` out of its
   host addresses, so on a loopback-only host the server offers no candidate at
   all and ICE never starts. :func:`enable_loopback_ice` adds ``127.0.0.1`` when
   the machine has no other IPv4 address (or always, when forced). Chromium must
   then be started with ``--allow-loopback-in-peer-connection``.
2. **DTLS 1.3 ClientHello dropped.** With OpenSSL >= 3.5 (pyOpenSSL/cryptography
   wheels ship OpenSSL 3.5-4.x), aiortc's ``DTLS_METHOD`` context offers DTLS 1.3.
   After ICE completes, aiortc (DTLS client, ``a=setup:active``) sends that
   ClientHello and Chromium's DTLS server silently discards it: the browser's
   transport stats show packets received and none sent, ``dtlsState`` stays
   ``connecting`` and aiortc logs "DTLS handling timeout" until it gives up.
   Capping aiortc at DTLS 1.2 (what it negotiated with older OpenSSL builds)
   makes the handshake complete at once. :func:`cap_dtls_1_2` does that.

Each patch is idempotent and only touches the library when it is imported.
"""

from __future__ import annotations

import functools
from typing import Any

DTLS1_2_VERSION = 0xFEFD  # OpenSSL's DTLS1_2_VERSION


def _has_non_loopback_ipv4(get_host_addresses: Any) -> bool:
    return bool(get_host_addresses(True, False))


def enable_loopback_ice(force: bool = False) -> bool:
    """Let aioice offer ``127.0.0.1``; returns True when the patch is active."""
    import aioice.ice as ice

    current = ice.get_host_addresses
    if getattr(current, "_clearway_loopback", False):
        return True
    original = current
    if not force and _has_non_loopback_ipv4(original):
        return False

    @functools.wraps(original)
    def get_host_addresses(use_ipv4: bool, use_ipv6: bool) -> list[str]:
        addresses = list(original(use_ipv4, use_ipv6))
        if use_ipv4 and "127.0.0.1" not in addresses:
            addresses.append("127.0.0.1")
        return addresses

    get_host_addresses._clearway_loopback = True  # type: ignore[attr-defined]
    ice.get_host_addresses = get_host_addresses
    return True


def cap_dtls_1_2() -> None:
    """Make aiortc negotiate DTLS 1.2 (see the module docstring for why)."""
    from aiortc import rtcdtlstransport as dt

    original = dt.RTCCertificate._create_ssl_context
    if getattr(original, "_clearway_dtls12", False):
        return

    @functools.wraps(original)
    def _create_ssl_context(self: Any, *args: Any, **kwargs: Any) -> Any:
        ctx = original(self, *args, **kwargs)
        ctx.set_max_proto_version(DTLS1_2_VERSION)
        return ctx

    _create_ssl_context._clearway_dtls12 = True  # type: ignore[attr-defined]
    dt.RTCCertificate._create_ssl_context = _create_ssl_context


def apply(loopback: str = "auto") -> dict[str, bool]:
    """Apply both fixes; ``loopback`` is ``"auto"``, ``"on"`` or ``"off"``."""
    cap_dtls_1_2()
    active = False if loopback == "off" else enable_loopback_ice(force=loopback == "on")
    return {"dtls_1_2": True, "loopback_ice": active}
