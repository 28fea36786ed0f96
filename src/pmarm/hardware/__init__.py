"""From simulation to the arm: devices, their transports and a twin to test against
(docs/hardware.md).

``connect(url, scenario)`` opens a device (``udp://host:port``, ``modbus://host:port``) that
the real-time loop drives (:mod:`pmarm.experiment.realtime`; ``pmarm hw run``, or
``pmarm.run(..., device=...)``); ``serve_arm(scenario, url)`` runs the scenario's arm in real
time behind one of them (``pmarm serve-arm``).
"""

from __future__ import annotations

import ipaddress
import socket
from urllib.parse import urlsplit

from ..experiment.realtime import Device, DeviceStopped, Measurement, restore, scheduling

__all__ = ["connect", "serve_arm", "parse_url", "Device", "Measurement", "DeviceStopped",
           "TRANSPORTS"]

#: the transports by URL scheme; ``udp`` is the default (it holds 1 kHz, docs/hardware.md)
TRANSPORTS = ("udp", "modbus")


def parse_url(url: object, what: str = "--device") -> tuple[str, str, int]:
    """``(scheme, host, port)`` of a device URL such as ``udp://127.0.0.1:5600``, or a
    ValueError naming ``what``."""
    if not isinstance(url, str):
        raise ValueError(f"{what} must be a URL such as udp://127.0.0.1:5600, got {url!r}")
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in TRANSPORTS or not parts.hostname or port is None:
        raise ValueError(f"{what} must be a URL <transport>://<host>:<port> with transport "
                         f"{' or '.join(TRANSPORTS)} (e.g. udp://127.0.0.1:5600), got {url!r}")
    return parts.scheme, parts.hostname, port


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine's loopback interface only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
        except OSError:
            return False


def connect(url: str, scenario) -> Device:
    """The device at ``url`` for ``scenario``'s channels (its ``[hardware]`` table holds the
    Modbus register map): a :class:`~.udp.UdpDevice` or a :class:`~.modbus.ModbusDevice`."""
    scheme, host, port = parse_url(url)
    try:
        if scheme == "udp":
            from .udp import UdpDevice

            return UdpDevice(host, port, scenario)
        from .modbus import ModbusDevice

        return ModbusDevice(host, port, scenario)
    except OSError as exc:  # no route, an unknown host, a refused connection
        raise ValueError(f"--device {url}: cannot reach it ({exc})") from None


def serve_arm(scenario, url: str, *, allow_remote: bool = False, fault: str | None = None,
              fault_at: float = 0.0, fault_trial: int | None = None, ready=None,
              stop=None) -> None:
    """Run ``scenario``'s arm (:class:`~.twin.Twin`) in real time at ``url`` until ``stop()``
    (or for ever); ``ready(url, scheduling)`` once it listens (port 0: a free one, named in that
    URL; ``scheduling`` says which scheduler the twin got, ``[hardware] priority``). An
    address other than loopback is refused unless ``allow_remote``: the twin answers whoever
    reaches it."""
    scheme, host, port = parse_url(url, "the address")
    if ":" in host:
        raise ValueError(f"serve-arm listens on IPv4 addresses (e.g. 127.0.0.1), got {host!r}")
    if not allow_remote and not is_loopback(host):
        raise ValueError(f"serve-arm listens on loopback only (127.0.0.1, localhost) unless told "
                         f"otherwise (--allow-remote); got {host!r}")
    from .twin import Twin

    twin = Twin(scenario, fault=fault, fault_at=fault_at, fault_trial=fault_trial)
    old, how = scheduling(scenario.hardware.priority)  # for the twin's whole life
    said = None if ready is None else (lambda p: ready(f"{scheme}://{host}:{p}", how))
    try:
        if scheme == "udp":
            from .udp import serve_udp

            serve_udp(twin, host, port, ready=said, stop=stop)
        else:
            from .modbus import serve_modbus

            serve_modbus(twin, host, port, ready=said, stop=stop)
    except OSError as exc:  # the port taken, an address not of this machine
        raise ValueError(f"serve-arm cannot listen on {scheme}://{host}:{port}: "
                         f"{exc.strerror or exc}") from None
    finally:
        restore(old)
