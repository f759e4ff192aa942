"""
The DDS transport of the graph's processes: UDPv4, without Fast DDS's shared memory.

Why (docs/performance.md, "Realtime with the ROS tools beside it"): when Fast DDS 3.2
(rmw_fastrtps, Kilted) discovers a new participant, its discovery thread opens that
participant's shared-memory port while it holds the discovery (PDP) mutex, and every message
the process receives waits for that mutex first (``MessageReceiver::processCDRMsg`` →
``PDP::assert_remote_participant_liveliness``). Opening runs the port's health check, which
sleeps the port owner's ``port_wait_timeout_ms`` (a third of its ``healthy_check_timeout_ms``:
333 ms by default) whenever a listener of the port has not answered yet. Each ``ros2 topic hz``
or ``ros2 param get`` started beside a realtime run could so stop the controller's inputs for
0.2-0.33 s. A process without the shared-memory transport never opens such a port.

``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` makes rmw_fastrtps add its own shared-memory
transport whatever ``FASTDDS_BUILTIN_TRANSPORTS`` says, so this host-only discovery is written
as a Fast DDS profile instead (what rmw_fastrtps sets for LOCALHOST, the shared memory left
out) and the range given to rmw is ``SYSTEM_DEFAULT``. Other ranges keep rmw's discovery and
take ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``. A user's own ``FASTDDS_DEFAULT_PROFILES_FILE`` or
``FASTDDS_BUILTIN_TRANSPORTS`` is left as it is.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
import socket
import tempfile
from typing import Mapping, Sequence

__all__ = ['builtin_udp_transport', 'describe_transport', 'graph_transport',
           'localhost_profile']

#: The profile's name, also the start of its file name (how :func:`describe_transport` knows it).
PROFILE_NAME = 'resonant_ctrl_localhost_udp'
#: How often a graph participant announces itself [ns] (Fast DDS: every 3 s): a new tool
#: learns of the graph at the next announcement.
ANNOUNCEMENT_NS = 250_000_000
#: How many participants per host the initial peers reach (rmw_fastrtps's LOCALHOST value).
MAX_INITIAL_PEERS_RANGE = 32
#: The socket buffer a graph participant asks for [bytes]; Linux grants twice
#: min(this, ``net.core.rmem_max``). The system default (208 KiB) holds about 40 ms of the
#: graph's 1 kHz streams at one reader: the recorder, at normal priority, lost messages
#: whenever the ROS tools beside a realtime run kept it off the CPU longer than that
#: (docs/performance.md, "The recorder beside the tools").
SOCKET_BUFFER_BYTES = 4 * 1024 * 1024


def localhost_profile(peers: Sequence[str] = ()) -> str:
    """
    Return the Fast DDS XML profile of host-only discovery over UDPv4, without shared memory.

    ``peers`` are further IPv4 addresses to discover (``ROS_STATIC_PEERS``), besides 127.0.0.1.
    """
    addresses = ['127.0.0.1', *(a for a in peers if a != '127.0.0.1')]
    locators = ''.join(
        f'            <locator><udpv4><address>{address}</address></udpv4></locator>\n'
        for address in addresses)
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- Written by resonant_ctrl (resonant_ctrl/graph/transport.py): host-only discovery as
     rmw_fastrtps's LOCALHOST range sets it, over UDPv4 only: no shared-memory transport. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>{MAX_INITIAL_PEERS_RANGE}</maxInitialPeersRange>
        <receiveBufferSize>{SOCKET_BUFFER_BYTES}</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="{PROFILE_NAME}" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>0</sec><nanosec>{ANNOUNCEMENT_NS}</nanosec></leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList><locator/></metatrafficUnicastLocatorList>
          <initialPeersList>
{locators}          </initialPeersList>
        </builtin>
        <userTransports><transport_id>udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def _static_peers(value: str) -> list[str]:
    """Resolve ``ROS_STATIC_PEERS`` (semicolon-separated names or addresses) to IPv4."""
    peers = []
    for name in (part.strip() for part in value.split(';')):
        if not name:
            continue
        try:
            peers.append(socket.gethostbyname(name))
        except OSError as error:
            raise ValueError(f'ROS_STATIC_PEERS: cannot resolve {name!r} to an IPv4 address '
                             f'({error}); give an address or a name this host resolves') from None
    return peers


def builtin_udp_transport(limits: Sequence[int | None] = ()) -> str:
    """
    Return ``FASTDDS_BUILTIN_TRANSPORTS`` for UDPv4 with :data:`SOCKET_BUFFER_BYTES` sockets.

    Fast DDS refuses the whole transport when ``sockets_size`` exceeds what the OS allows, so
    the size is capped by ``limits`` (default: ``net.core.rmem_max`` and ``wmem_max``; a
    limit that cannot be read counts as no limit).
    """
    if not limits:
        limits = [_sysctl(f'/proc/sys/net/core/{name}') for name in ('rmem_max', 'wmem_max')]
    size = min([SOCKET_BUFFER_BYTES, *(limit for limit in limits if limit)])
    return f'UDPv4?sockets_size={size}'


def _sysctl(path: str) -> int | None:
    try:
        return int(Path(path).read_text(encoding='ascii').split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _write_profile(text: str) -> Path:
    """Write ``text`` once under the temporary folder, named by its content; return the path."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f'{PROFILE_NAME}_{digest}.xml'
    if not path.is_file() or path.read_text(encoding='utf-8') != text:
        partial = path.with_name(f'{path.name}.{os.getpid()}')
        partial.write_text(text, encoding='utf-8')
        partial.replace(path)
    return path


def graph_transport(env: Mapping[str, str]) -> dict[str, str]:
    """
    Return the variables that put a graph process of environment ``env`` on UDPv4 only.

    Empty when the user chose a Fast DDS profile (or, beyond LOCALHOST, the built-in
    transports), or when discovery is off.
    Raises ``ValueError`` when a static peer cannot be resolved.
    """
    if 'FASTDDS_DEFAULT_PROFILES_FILE' in env:
        return {}
    discovery = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if discovery == 'LOCALHOST':  # rmw_fastrtps ignores FASTDDS_BUILTIN_TRANSPORTS here
        peers = _static_peers(env.get('ROS_STATIC_PEERS', ''))
        profile = _write_profile(localhost_profile(peers))
        return {'FASTDDS_DEFAULT_PROFILES_FILE': str(profile),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}
    if discovery in ('SUBNET', 'SYSTEM_DEFAULT') and 'FASTDDS_BUILTIN_TRANSPORTS' not in env:
        return {'FASTDDS_BUILTIN_TRANSPORTS': builtin_udp_transport()}
    return {}


def describe_transport(env: Mapping[str, str]) -> str:
    """Return the discovery range and transport of ``env`` as the run's first line says them."""
    profile = env.get('FASTDDS_DEFAULT_PROFILES_FILE', '')
    if Path(profile).name.startswith(PROFILE_NAME):
        return 'LOCALHOST (UDPv4, no shared memory)'
    discovery = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if env.get('FASTDDS_BUILTIN_TRANSPORTS', '').split('?')[0] == 'UDPv4':
        return f'{discovery} (UDPv4, no shared memory)'
    return discovery
