"""Two interoperability fixes for aiortc (the WebRTC stack under streamlit-webrtc).

Both were found by running the app and a real Chromium inside a network
namespace that has only ``lo`` up (how the browser test runs):

1. **No loopback ICE candidate.** ``aioice`` leaves ``127.0.0.1`` out of its
   host addresses, so on a loopback-only host the server offers no candidate at
   all and ICE never starts. :func:`enable_loopback_ice` adds ``127.0.0.1`` when
   the machine has no other IPv4 address (or always, when forced). Chromium must
   then be started with ``--allow-loopback-in-peer-connection``.
2. **DTLS 1.3 with aiortc < 1.17.** With OpenSSL >= 3.5 (the pyOpenSSL/cryptography wheels
   ship OpenSSL 3.5-4.x), aiortc's ``DTLS_METHOD`` context offers DTLS 1.3. aiortc 1.16 and older
   write the handshake flight as one blob and let records span datagrams, which RFC 9147 forbids
   for DTLS 1.3 ("Records MUST NOT span datagrams"). With aiortc 1.16 and no cap, Chromium's
   DTLS 1.3 server never answers, the handshake never completes ("DTLS handling timeout") and
   no video flows.
   aiortc 1.17 sets ``OP_NO_QUERY_MTU`` and a ciphertext MTU on each connection, so every
   record fits its datagram, and DTLS 1.3 with Chromium works. :func:`cap_dtls_1_2` caps the
   old versions at DTLS 1.2 (what they negotiated with older OpenSSL builds);
   :func:`needs_dtls_cap` says which versions get it.

Each patch is idempotent and only touches the library when it is imported.
"""

from __future__ import annotations

import functools
from typing import Any

DTLS1_2_VERSION = 0xFEFD  # OpenSSL's DTLS1_2_VERSION
FIXED_IN = (1, 17)  # aiortc 1.17.0: "Records MUST NOT span datagrams" (RFC 9147), MTU set per connection


def _version_tuple(version: str) -> tuple[int, ...]:
    """``"1.17.2"`` -> ``(1, 17, 2)``; a pre-release tail (``"1.17.0rc1"``) counts as its release."""
    import re

    return tuple(int(p) for p in re.findall(r"\d+", re.match(r"[\d.]*", version).group(0)))


def needs_dtls_cap(aiortc_version: str) -> bool:
    """True for the aiortc versions that must be held at DTLS 1.2 (before 1.17, see the module doc)."""
    return _version_tuple(aiortc_version) < FIXED_IN


def aiortc_version() -> str:
    from importlib.metadata import version

    return version("aiortc")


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


def apply(loopback: str = "auto", version: str | None = None, dtls_cap: str = "auto") -> dict[str, bool]:
    """Apply the fixes this aiortc needs; ``loopback`` and ``dtls_cap`` are ``"auto"``, ``"on"`` or ``"off"``.

    ``version`` is the installed aiortc's (looked up when ``None``); with ``dtls_cap="auto"`` the
    DTLS 1.2 cap is applied only where :func:`needs_dtls_cap` says so. A cap once applied stays
    for the process.
    """
    cap = needs_dtls_cap(version or aiortc_version()) if dtls_cap == "auto" else dtls_cap == "on"
    if cap:
        cap_dtls_1_2()
    active = False if loopback == "off" else enable_loopback_ice(force=loopback == "on")
    return {"dtls_1_2": cap, "loopback_ice": active}
