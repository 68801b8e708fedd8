"""The Dask cluster of an archive run: a private local one, or a remote one over TLS.

* A **local cluster** (:func:`local_cluster`) speaks TLS with a temporary
  certificate that exists only in this process's memory (``security=True``): its
  worker processes get it from their nanny, nobody else has it, so another local
  user who finds its port cannot connect, let alone run code on the workers. Its
  scheduler serves no HTTP routes (no dashboard, no JSON API) on an ephemeral port
  of 127.0.0.1, unless a dashboard address is asked for.
* A **remote scheduler** (:func:`connect_scheduler`) is reached within
  :data:`CONNECT_TIMEOUT_S`, with the TLS files of a security file
  (:func:`load_security`) when one is given.

Dask is imported inside these functions only.
"""

from __future__ import annotations

import logging
import os
from typing import Any

from ..errors import InputError, NimscoreError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "ClusterError",
    "connect_scheduler",
    "load_security",
    "local_cluster",
    "probe_scheduler",
]

log = logging.getLogger(__name__)

#: Longest wait for a remote scheduler to answer (s).
CONNECT_TIMEOUT_S = 5.0


class ClusterError(NimscoreError, OSError):
    """The Dask scheduler could not be reached, or refused this client."""


def load_security(path: str | os.PathLike[str]) -> Any:
    """A :class:`distributed.Security` from a Dask security file (YAML).

    The file holds Dask's own configuration keys, as a scheduler's and workers'
    ``DASK_CONFIG`` file does::

        distributed:
          comm:
            require-encryption: true
            tls:
              ca-file: ca.pem          # the cluster's CA
              client:
                cert: client-cert.pem  # this client's certificate
                key: client-key.pem    # and its key (may be in cert)

    Relative file names are relative to the security file's folder.

    Raises
    ------
    InputError
        If the file cannot be read, is not such YAML, lacks ``ca-file`` or ``cert``,
        or names a certificate or key file that does not exist.
    """
    import yaml  # type: ignore[import-untyped]
    from distributed import Security

    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as stream:
            config = yaml.safe_load(stream)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError("--security", f"{name}: {exc}") from exc
    tls = _tls_section(name, config)
    folder = os.path.dirname(os.path.abspath(name))
    files = {
        "tls_ca_file": tls.get("ca-file"),
        "tls_client_cert": (tls.get("client") or {}).get("cert"),
        "tls_client_key": (tls.get("client") or {}).get("key"),
    }
    for key in ("tls_ca_file", "tls_client_cert"):
        if not files[key]:
            raise InputError("--security", f"{name}: distributed.comm.tls lacks {key}")
    resolved = {k: os.path.join(folder, v) for k, v in files.items() if v}
    for value in resolved.values():
        if not os.path.isfile(value):
            raise InputError("--security", f"{name}: no such file {value}")
    return Security(require_encryption=True, **resolved)


def _tls_section(name: str, config: Any) -> dict[str, Any]:
    """``distributed.comm.tls`` of a loaded security file, checked to be a mapping."""
    section: Any = config
    for key in ("distributed", "comm", "tls"):
        section = section.get(key) if isinstance(section, dict) else None
    if not isinstance(section, dict):
        raise InputError("--security", f"{name}: no distributed.comm.tls section")
    return section


def connect_scheduler(address: str, security: Any = None) -> Any:
    """A client of the scheduler at `address`, or a :class:`ClusterError` within
    :data:`CONNECT_TIMEOUT_S`.

    `security`: a :class:`distributed.Security` (:func:`load_security`), or None.
    """
    from dask.distributed import Client

    probe_scheduler(address, security)
    try:
        return Client(address, security=security, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, ValueError, TypeError) as exc:  # refused, timed out, bad address
        raise ClusterError(_cannot(address, exc)) from exc


def _cannot(address: str, exc: BaseException) -> str:
    """The one-line message of a scheduler that cannot be reached."""
    return (
        f"scheduler {address}: cannot connect within {CONNECT_TIMEOUT_S:g} s "
        f"({type(exc).__name__}: {exc})"
    )


def probe_scheduler(address: str, security: Any = None) -> None:
    """Open (and close) one connection to `address`, within :data:`CONNECT_TIMEOUT_S`.

    Checked before a ``Client`` is made: a client that fails to connect keeps
    trying to close itself for another 10 s when it is collected.

    Raises
    ------
    ClusterError
        If `address` is not an address, nothing there answers in time (a listener
        that never speaks included), or it refuses this process's TLS (or its lack
        of it).
    InputError
        A ``tls://`` address without `security`, or `security` (which requires
        encryption) with an address that is not ``tls://``.
    """
    import asyncio

    from distributed import Security
    from distributed.comm import connect
    from distributed.comm.addressing import get_address_host_port

    try:
        get_address_host_port(address)
    except (ValueError, TypeError) as exc:
        raise ClusterError(f"scheduler {address}: not a scheduler address ({exc})") from exc
    if security is None and address.startswith("tls://"):
        raise InputError("--security", f"scheduler {address} speaks TLS: give its security file")
    if getattr(security, "require_encryption", False) and not address.startswith("tls://"):
        # distributed itself refuses such a connection with a bare RuntimeError
        raise InputError(
            "--security", f"scheduler {address}: a security file needs a tls:// address"
        )
    args = (security or Security()).get_connection_args("client")

    async def probe() -> None:
        comm = await connect(address, timeout=CONNECT_TIMEOUT_S, **args)
        await comm.close()

    try:
        # connect's timeout covers the TCP connect, not the handshake read after it: a
        # listener that never speaks (an HTTP port, the dashboard's 8787) would hang it
        asyncio.run(asyncio.wait_for(probe(), CONNECT_TIMEOUT_S))
    except (OSError, ValueError, TypeError) as exc:  # refused, timed out, TLS refused
        raise ClusterError(_cannot(address, exc)) from exc


def local_cluster(n_workers: int, dashboard: str | None = None) -> Any:
    """A private LocalCluster: TLS with a temporary certificate, no HTTP routes.

    Parameters
    ----------
    n_workers : int
        Worker processes, one thread each.
    dashboard : str, optional
        Serve Dask's dashboard at this address (``"127.0.0.1:8787"``); by default
        the scheduler's HTTP server has no routes at all and listens on an ephemeral
        port of 127.0.0.1 only.
    """
    import dask
    from dask.distributed import LocalCluster

    options: dict[str, Any] = {"dashboard_address": dashboard}
    config: dict[str, Any] = {}
    if dashboard is None:
        # dashboard_address=None still serves /json, /metrics and more on 8787.
        options["dashboard_address"] = "127.0.0.1:0"
        options["scheduler_kwargs"] = {"dashboard": False}
        config["distributed.scheduler.http.routes"] = []
    with dask.config.set(config):
        return LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True,
            host="127.0.0.1", security=True, protocol="tls", **options,
        )  # fmt: skip
