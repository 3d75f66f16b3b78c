"""QoS profiles as a bag stores them: rosbags ``Qos`` values and rosbag2's YAML (version 9).

Each connection of a bag stores the QoS its publishers offered (``offered_qos_profiles``, in the
channel metadata of the MCAP file and in ``metadata.yaml``): what a player should offer. This
module needs no ROS installation; the rclpy profiles of the package's topics are in
:mod:`dpf_control.ros.qos`.
"""

from __future__ import annotations

from typing import Any

import yaml
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from dpf_control.bags.errors import BagError
from dpf_control.bags.metadata import load_yaml

__all__ = ['make_qos', 'qos_from_dicts', 'qos_to_dict']


def make_qos(*, reliable: bool = True, transient_local: bool = False, depth: int = 10) -> Qos:
    """A rosbag2 QoS profile (keep-last ``depth``) to store with a connection."""
    zero = QosTime(0, 0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )



def qos_to_dict(qos: Qos) -> dict[str, object]:
    """A QoS profile as rosbag2 (format version 9) stores it in YAML."""
    def dur(t: QosTime) -> dict[str, int]:
        return {'sec': t.sec, 'nsec': t.nsec}

    return {
        'history': qos.history.name.lower(),
        'depth': qos.depth,
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': dur(qos.deadline),
        'lifespan': dur(qos.lifespan),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': dur(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': qos.avoid_ros_namespace_conventions,
    }


def qos_from_dicts(items: object) -> tuple[Qos, ...]:
    """QoS profiles from rosbag2's YAML (a list of dicts, or its text); unknown values kept
    as ``UNKNOWN``.

    Raises:
        BagError: Not a list of QoS mappings.
    """
    if isinstance(items, str):
        try:
            items = load_yaml(items) if items.strip() else []
        except yaml.YAMLError as err:
            raise BagError(f'bad offered_qos_profiles: {err}') from err
    if not isinstance(items, list):
        raise BagError(f'bad offered_qos_profiles: {items!r}')
    out = []
    enums = {'history': QosHistory, 'reliability': QosReliability,
             'durability': QosDurability, 'liveliness': QosLiveliness}
    for item in items:
        if not isinstance(item, dict):
            raise BagError(f'bad QoS profile: {item!r}')
        values: dict[str, Any] = {}         # the enum members of each key
        for key, enum in enums.items():
            value = item.get(key, 'unknown')
            try:
                values[key] = enum(value) if isinstance(value, int) else enum[str(value).upper()]
            except (KeyError, ValueError):
                values[key] = enum['UNKNOWN']

        def dur(key: str, item: dict = item) -> QosTime:
            value = item.get(key) or {}
            return QosTime(int(value.get('sec', 0)), int(value.get('nsec', 0)))

        out.append(Qos(
            history=values['history'], depth=int(item.get('depth', 0)),
            reliability=values['reliability'],
            durability=values['durability'],
            deadline=dur('deadline'), lifespan=dur('lifespan'),
            liveliness=values['liveliness'],
            liveliness_lease_duration=dur('liveliness_lease_duration'),
            avoid_ros_namespace_conventions=bool(item.get('avoid_ros_namespace_conventions')),
        ))
    return tuple(out)

