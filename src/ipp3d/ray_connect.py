"""Connecting to a Ray cluster with a fast, one-line failure when nothing is there.

``ray.init(address="HOST:PORT")`` retries for many minutes when no Ray head listens at
that address. :func:`connect_ray` first checks with a plain TCP connection that something
listens at ``HOST:PORT`` and reports a :class:`~ipp3d.errors.ConfigError` at once if not,
the same error that ``--ray-address auto`` gives without a running cluster.
"""

from __future__ import annotations

import socket

from ipp3d.errors import ConfigError

CONNECT_TIMEOUT_S = 5.0
"""How long the TCP check waits for the head node to accept a connection."""
RAY_CLIENT_SCHEME = "ray://"
"""Prefix of a Ray Client address (``ray://HOST:PORT``)."""
NAMED_ADDRESSES = ("auto", "local")
"""Addresses that Ray resolves itself (a running local cluster, or a new local instance)."""


def _cannot_connect(address: str, reason: str) -> ConfigError:
    return ConfigError(f"--ray-address {address}: cannot connect to Ray ({reason})")


def split_host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``[ray://]HOST:PORT`` address; None for a named address.

    IPv6 hosts are written in brackets, ``[::1]:6379``. A malformed address is a
    :class:`ConfigError`.
    """
    text = address.strip()
    if text.removeprefix(RAY_CLIENT_SCHEME).lower() in NAMED_ADDRESSES:
        return None
    text = text.removeprefix(RAY_CLIENT_SCHEME)
    host, sep, port_text = text.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 2**16:
        raise _cannot_connect(address, "expected HOST:PORT, e.g. 127.0.0.1:6379, or 'auto'")
    return host, int(port_text)


def check_listening(host: str, port: int, timeout: float = CONNECT_TIMEOUT_S) -> str | None:
    """None if a TCP connection to ``host:port`` succeeds, else why it failed."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return None
    except TimeoutError:
        return f"no answer from {host}:{port} within {timeout:g} s"
    except OSError as exc:
        return f"nothing listens at {host}:{port}: {exc.strerror or exc}"


def connect_ray(address: str | None) -> None:
    """Attach this process to the Ray cluster at ``address`` unless Ray is initialised.

    ``address`` is ``HOST:PORT``, ``ray://HOST:PORT``, ``auto`` (the cluster started
    with ``ray start`` on this machine), or None / ``local`` for a new local instance.
    Every failure to connect is a one-line :class:`ConfigError`.
    """
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray-address needs Ray: pip install 'ipp3d[ray]'") from None
    if ray.is_initialized():
        return
    if address is not None:
        host_port = split_host_port(address)
        if host_port is not None:
            reason = check_listening(*host_port)
            if reason is not None:
                raise _cannot_connect(address, reason)
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    except (ConnectionError, RuntimeError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise _cannot_connect(address or "local", reason) from None
