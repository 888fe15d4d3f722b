#!/usr/bin/env python3
"""Golden CDR files for radar-msgs, made by an independent implementation: rosbags.

Reads the sample messages in samples.json (type name -> list of messages, as JSON in the
shape radar-msgs' serde types use), builds each with rosbags' typesys from our .msg files
(radar_msgs) and from rosbags' own ROS 2 Jazzy store (the standard types), and writes

    cdr/<Type>_<index>.cdr      little endian, as ROS 2 sends it
    cdr/<Type>_<index>.be.cdr   big endian (decoding only)

It also checks, with rosbags:
  * that our copies of the standard .msg files (msgs/std_interfaces) define the same fields
    and constants as rosbags' Jazzy store (a package the store lacks, ackermann_msgs, is
    registered from our copy);
  * that the offered_qos_profiles YAML files in qos/ parse to the policies named below.

The Rust test tests/golden.rs encodes the same samples and compares bytes exactly, and
decodes these files back. Rerun after changing a .msg file or samples.json:

    python3 -m venv /tmp/msgs-venv && /tmp/msgs-venv/bin/pip install rosbags
    /tmp/msgs-venv/bin/python msgs/tests/data/generate.py

(made with rosbags 0.11.9; the files are deterministic: rerunning changes nothing).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from rosbags.interfaces import Nodetype, QosDurability, QosHistory, QosReliability
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

DATA = Path(__file__).resolve().parent
MSGS = DATA.parent.parent

DTYPES = {
    'bool': np.bool_,
    'byte': np.uint8,
    'char': np.uint8,
    'int8': np.int8,
    'uint8': np.uint8,
    'int16': np.int16,
    'uint16': np.uint16,
    'int32': np.int32,
    'uint32': np.uint32,
    'int64': np.int64,
    'uint64': np.uint64,
    'float32': np.float32,
    'float64': np.float64,
}

# qos/<file>: (history, depth, reliability, durability) that file must parse to.
QOS_FILES = {
    'default.yaml': [(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE)],
    'latched_1.yaml': [
        (QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL),
    ],
    'best_effort_keep_all.yaml': [
        (QosHistory.KEEP_ALL, 0, QosReliability.BEST_EFFORT, QosDurability.VOLATILE),
    ],
}


def build(store, typename: str, value: dict):
    """Make a rosbags message object of typename from its JSON form."""
    _, fields = store.fielddefs[typename]
    kwargs = {}
    for name, (nodetype, desc) in fields:
        item = value[name]
        if nodetype == Nodetype.BASE:
            kwargs[name] = item
        elif nodetype == Nodetype.NAME:
            kwargs[name] = build(store, desc, item)
        else:
            (subtype, subdesc), _ = desc
            if subtype == Nodetype.BASE and subdesc[0] == 'string':
                kwargs[name] = list(item)
            elif subtype == Nodetype.BASE:
                kwargs[name] = np.array(item, dtype=DTYPES[subdesc[0]])
            else:
                kwargs[name] = [build(store, subdesc, x) for x in item]
    return store.types[typename](**kwargs)


def plain(store, typename: str, message) -> dict:
    """The JSON form of a rosbags message object."""
    _, fields = store.fielddefs[typename]
    out = {}
    for name, (nodetype, desc) in fields:
        item = getattr(message, name)
        if nodetype == Nodetype.BASE:
            out[name] = item
        elif nodetype == Nodetype.NAME:
            out[name] = plain(store, desc, item)
        else:
            (subtype, subdesc), _ = desc
            if subtype == Nodetype.BASE:
                out[name] = [x.item() if hasattr(x, 'item') else x for x in item]
            else:
                out[name] = [plain(store, subdesc, x) for x in item]
    return out


def check_standard_definitions(store) -> dict:
    """Our standard .msg copies must match rosbags' ROS 2 Jazzy store; the types it lacks
    (packages outside ROS 2's core, such as ackermann_msgs) are returned, to register."""
    missing = {}
    for path in sorted((MSGS / 'std_interfaces').glob('*/msg/*.msg')):
        typename = f'{path.parent.parent.name}/msg/{path.stem}'
        ours = get_types_from_msg(path.read_text(), typename)[typename]
        if typename not in store.fielddefs:
            missing[typename] = ours
            print(f'new {typename}: not in rosbags Jazzy, registered from our copy')
            continue
        if ours != store.fielddefs[typename]:
            sys.exit(f'{path}: differs from rosbags Jazzy {typename}:\n{ours}\n{store.fielddefs[typename]}')
        print(f'ok  {typename} matches ROS 2 Jazzy')
    return missing


def check_qos() -> None:
    for name, expected in QOS_FILES.items():
        text = (DATA / 'qos' / name).read_text()
        got = [(q.history, q.depth, q.reliability, q.durability) for q in parse_qos(text)]
        if got != expected:
            sys.exit(f'qos/{name}: parses to {got}, expected {expected}')
        print(f'ok  qos/{name}')


def main() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    types = check_standard_definitions(store)
    for path in sorted((MSGS / 'radar_msgs' / 'msg').glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'radar_msgs/msg/{path.stem}'))
    store.register(types)

    samples = json.loads((DATA / 'samples.json').read_text())
    out = DATA / 'cdr'
    out.mkdir(exist_ok=True)
    for old in out.glob('*.cdr'):
        old.unlink()
    for typename, messages in samples.items():
        short = typename.rsplit('/', 1)[1]
        for index, value in enumerate(messages):
            message = build(store, typename, value)
            little = bytes(store.serialize_cdr(message, typename, little_endian=True))
            big = bytes(store.serialize_cdr(message, typename, little_endian=False))
            for data in (little, big):
                back = plain(store, typename, store.deserialize_cdr(data, typename))
                if json.dumps(back, sort_keys=True) != json.dumps(value, sort_keys=True):
                    sys.exit(f'{typename}[{index}]: round trip differs:\n{back}\n{value}')
            (out / f'{short}_{index}.cdr').write_bytes(little)
            (out / f'{short}_{index}.be.cdr').write_bytes(big)
            print(f'ok  cdr/{short}_{index}.cdr ({len(little)} bytes)')
    check_qos()


if __name__ == '__main__':
    main()
