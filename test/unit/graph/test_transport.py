"""The graph's processes on UDPv4 without shared memory: ``resonant_ctrl.graph.transport``."""

from pathlib import Path
import xml.etree.ElementTree as ElementTree

import pytest

from resonant_ctrl.graph.environment import node_environment
from resonant_ctrl.graph.transport import (
    builtin_udp_transport, describe_transport, graph_transport, localhost_profile,
    SOCKET_BUFFER_BYTES)

NS = {'dds': 'http://www.eprosima.com'}


def _participant(text: str) -> ElementTree.Element:
    root = ElementTree.fromstring(text)
    participant = root.find('dds:profiles/dds:participant', NS)
    assert participant is not None and participant.get('is_default_profile') == 'true'
    return participant


def _peers(participant: ElementTree.Element) -> list[str]:
    return [a.text for a in participant.iterfind(
        'dds:rtps/dds:builtin/dds:initialPeersList/dds:locator/dds:udpv4/dds:address', NS)]


def test_the_profile_is_rmws_localhost_discovery_without_shared_memory():
    root = ElementTree.fromstring(localhost_profile())
    types = [t.text for t in root.iterfind('.//dds:transport_descriptor/dds:type', NS)]
    assert types == ['UDPv4']  # and no SHM descriptor
    participant = _participant(localhost_profile())
    assert participant.find('dds:rtps/dds:useBuiltinTransports', NS).text == 'false'
    assert _peers(participant) == ['127.0.0.1']
    assert participant.find('dds:rtps/dds:builtin/dds:metatrafficUnicastLocatorList/'
                            'dds:locator', NS) is not None  # no multicast discovery
    assert root.find('.//dds:maxInitialPeersRange', NS).text == '32'
    # Announced every 0.25 s (Fast DDS: 3 s): a tool started beside the graph finds it at once.
    announcement = participant.find('dds:rtps/dds:builtin/dds:discovery_config/'
                                    'dds:leaseAnnouncement', NS)
    assert (announcement.find('dds:sec', NS).text, announcement.find('dds:nanosec', NS).text) == (
        '0', '250000000')
    # Sockets that hold more than the system's 208 KiB (Fast DDS lowers it to what the OS
    # allows): a reader at normal priority loses nothing while the tools hold it off the CPU.
    assert root.find('.//dds:transport_descriptor/dds:receiveBufferSize', NS).text == str(
        SOCKET_BUFFER_BYTES)


def test_the_builtin_transport_asks_for_large_sockets_within_the_os_limits():
    assert builtin_udp_transport([None, None]) == f'UDPv4?sockets_size={SOCKET_BUFFER_BYTES}'
    # Fast DDS refuses the transport when sockets_size exceeds rmem_max or wmem_max.
    assert builtin_udp_transport([212992, 8 << 20]) == 'UDPv4?sockets_size=212992'
    assert builtin_udp_transport([64 << 20, 64 << 20]) == (
        f'UDPv4?sockets_size={SOCKET_BUFFER_BYTES}')


def test_localhost_becomes_the_profile_and_keeps_the_static_peers():
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_STATIC_PEERS': '10.0.0.7; localhost;;127.0.0.1'}
    extra = graph_transport(env)
    assert extra['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    profile = Path(extra['FASTDDS_DEFAULT_PROFILES_FILE'])
    assert _peers(_participant(profile.read_text(encoding='utf-8'))) == ['127.0.0.1', '10.0.0.7']
    assert graph_transport(env) == extra  # the same file for the same peers
    assert describe_transport({**env, **extra}) == 'LOCALHOST (UDPv4, no shared memory)'


def test_a_static_peer_that_does_not_resolve_is_refused_by_name():
    refused = r"ROS_STATIC_PEERS: cannot resolve 'no-such-host\.invalid'"
    with pytest.raises(ValueError, match=refused):
        graph_transport({'ROS_STATIC_PEERS': 'no-such-host.invalid'})


def test_other_ranges_take_the_builtin_udp_transport_and_the_users_choice_stays():
    assert graph_transport({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}) == {
        'FASTDDS_BUILTIN_TRANSPORTS': builtin_udp_transport()}
    assert graph_transport({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                            'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'}) == {}
    assert graph_transport({'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'}) == {}
    assert graph_transport({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}) == {}
    assert describe_transport({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                               'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}) == (
        'SUBNET (UDPv4, no shared memory)')
    assert describe_transport({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', **graph_transport(
        {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})}) == 'SUBNET (UDPv4, no shared memory)'
    assert describe_transport({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}) == 'SUBNET'


def test_graph_processes_get_it_and_tools_keep_rmws_defaults():
    graph = node_environment(150, isolated=True, base={})
    assert graph['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert Path(graph['FASTDDS_DEFAULT_PROFILES_FILE']).is_file()
    tool = node_environment(150, isolated=True, base={}, graph=False)
    assert tool['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'FASTDDS_DEFAULT_PROFILES_FILE' not in tool
