"""The rosbags typestore of ROS 2 Jazzy, built once (about 0.1 s) and shared."""

import functools

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore


@functools.cache
def jazzy_typestore() -> Typestore:
    return get_typestore(Stores.ROS2_JAZZY)
