"""Is there a Dask scheduler at this address?  Asked with a bound on every wait.

``distributed.Client(address, timeout=...)`` bounds only the TCP connection: a
server that accepts it but does not speak Dask's protocol (a web server, a
dashboard port) or stops answering leaves the client waiting forever for the
handshake.  :func:`probe_scheduler` first reaches the address (``connect``
seconds), then sends the scheduler an ``identity`` request and waits
``handshake`` seconds for the reply, each ending in a one-line
:class:`~deltactl.errors.SchedulerError`.
"""

import asyncio
import concurrent.futures
import socket
import time

from deltactl.errors import InvalidInput, SchedulerError

__all__ = ["check_address", "probe_scheduler"]

_HINT = "give 'serial', 'local' or a scheduler address like tcp://host:8786"
#: Schemes whose address is a TCP host and port, reachable with a plain socket.
_TCP_SCHEMES = ("tcp", "tls", "ws", "wss")


def check_address(address):
    """``address`` if it is a Dask address with a known scheme (and a port, for TCP schemes).

    Raises
    ------
    InvalidInput
        One line naming the address.
    """
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import get_backend

    try:
        scheme, loc = parse_address(address)
        get_backend(scheme)
        if scheme in _TCP_SCHEMES:
            host, port = parse_host_port(loc)
            if not host or port is None:
                raise ValueError
    except (ValueError, TypeError):
        raise InvalidInput(f"scheduler {address!r}: {_HINT}") from None
    return address


def _reach(address, connect_s):
    """Open (and close) a TCP connection to ``address``, retrying refusals for ``connect_s`` seconds."""
    from distributed.comm.addressing import parse_address, parse_host_port

    host, port = parse_host_port(parse_address(address)[1])
    deadline = time.monotonic() + connect_s
    while True:
        left = deadline - time.monotonic()
        try:
            socket.create_connection((host, port), timeout=max(left, 0.01)).close()
            return
        except socket.gaierror as exc:
            why = f"cannot resolve {host}: {exc.strerror or exc}"
        except (TimeoutError, socket.timeout):
            why = "no answer"
        except ConnectionRefusedError:
            why = "connection refused"
            if deadline - time.monotonic() > 0.2:
                time.sleep(0.2)  # the scheduler may be starting: try again until the deadline
                continue
        except OSError as exc:
            why = exc.strerror or type(exc).__name__
        raise SchedulerError(f"cannot connect to the Dask scheduler at {address} within {connect_s:g} s "
                             f"({why}); check that the scheduler is running and the address is right")


async def _identity(address, connect_s):
    from distributed.comm import connect

    comm = await connect(address, timeout=connect_s)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _ask(address, connect_s, handshake_s):
    """The reply to an ``identity`` request, within ``handshake_s`` seconds of reaching ``address``."""

    async def bounded():
        return await asyncio.wait_for(_identity(address, connect_s), handshake_s)

    # A thread of its own, so that this works whether or not the caller runs an event loop.
    with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="deltactl-probe") as pool:
        return pool.submit(asyncio.run, bounded()).result()


def probe_scheduler(address, connect_s=10.0, handshake_s=10.0):
    """Check that a Dask scheduler answers at ``address``; return its identity.

    Parameters
    ----------
    address : str
        As ``check_address`` accepts it, e.g. ``tcp://host:8786``.
    connect_s : float
        Bound on reaching the address (s); refused connections are retried until then.
    handshake_s : float
        Bound on the reply once connected (s).

    Returns
    -------
    dict
        The scheduler's ``identity`` (``type``, ``address``, ``workers``, ...).

    Raises
    ------
    SchedulerError
        One line: the address cannot be reached, does not answer as a Dask
        scheduler in time, or is a worker's.
    """
    from distributed.comm.addressing import parse_address

    if parse_address(address)[0] in _TCP_SCHEMES:
        _reach(address, connect_s)
    try:
        info = _ask(address, connect_s, handshake_s)
    except (asyncio.TimeoutError, TimeoutError):
        raise SchedulerError(
            f"{address} accepted the connection but did not answer as a Dask scheduler within {handshake_s:g} s; "
            "check that it is the scheduler's address (port 8786 by default), not its dashboard's or another "
            "server's") from None
    except OSError as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise SchedulerError(f"cannot connect to the Dask scheduler at {address}: {first}") from None
    except Exception as exc:  # noqa: BLE001 - whatever a non-Dask server's reply makes the decoder raise
        raise SchedulerError(f"{address} did not answer as a Dask scheduler ({type(exc).__name__}); check that "
                             "it is the scheduler's address (port 8786 by default)") from None
    kind = info.get("type") if isinstance(info, dict) else None
    if kind == "Scheduler":
        return info
    what = f"is a Dask {kind}, not a scheduler" if isinstance(kind, str) else "did not answer as a Dask scheduler"
    raise SchedulerError(f"{address} {what}; give the scheduler's address (port 8786 by default)")
