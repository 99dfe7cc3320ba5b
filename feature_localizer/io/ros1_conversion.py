"""ROS 1 messages (as `rosbags` reads them) to their ROS 2 counterparts, for replay over DDS.

Field by field against the ROS 2 definition: names match case-insensitively (ROS 1's
``CameraInfo.K`` is ROS 2's ``k``), fields ROS 2 no longer has (``Header.seq``) are dropped, and
fields ROS 1 lacks get their zero value.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

ZEROS: dict[str, Any] = {'bool': False, 'string': '', 'wstring': ''}


class Ros1ToRos2:
    """Converts messages into instances of ``target``'s (ROS 2) classes."""

    def __init__(self, target: Typestore) -> None:
        self.target = target

    def convert(self, message: Any, msgtype: str) -> Any:
        """Return the ROS 2 ``msgtype`` message holding ``message``'s values."""
        fields = self.target.fielddefs[msgtype][1]
        source = {name.lower(): name for name in getattr(message, '__dataclass_fields__', {})}
        values = {}
        for name, (kind, detail) in fields:
            attribute = source.get(name.lower())
            value = getattr(message, attribute) if attribute is not None else None
            values[name] = self._value(kind, detail, value)
        return self.target.types[msgtype](**values)

    def cdr(self, message: Any, msgtype: str) -> bytes:
        """Return the ROS 2 CDR serialization of ``message`` converted to ``msgtype``."""
        return bytes(self.target.serialize_cdr(self.convert(message, msgtype), msgtype))

    def _value(self, kind: Nodetype, detail: Any, value: Any) -> Any:
        if kind == Nodetype.NAME:
            return self.convert(value, detail)
        if kind == Nodetype.BASE:
            if value is not None:
                return value
            return ZEROS.get(detail[0], 0)
        (item_kind, item_detail), length = detail
        if item_kind == Nodetype.NAME:
            items = list(value) if value is not None else [None] * (length or 0)
            return [self.convert(item, item_detail) for item in items]
        if value is not None:
            return value
        dtype = {'bool': np.bool_, 'string': object}.get(item_detail[0], item_detail[0])
        return np.zeros(length or 0, dtype=dtype)
