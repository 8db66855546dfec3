"""Messages kept serialised and published as bytes (rclpy's `publish` takes them as they are).

rclpy publishes a message object by converting it field by field into C and serialising it;
a node that publishes the same message layout at every step (the same frame names, joint
names and array lengths, only the numbers changing) can serialise it once and rewrite only
its numbers in the bytes. A `Wire` is such a template: the CDR bytes of a prototype message
(rclpy's own `serialize_message`) and where each numeric field lies in them, found by
walking the message's fields with CDR's alignment rules and checked against the prototype
at construction. The bytes it gives read back as the message with those numbers, as long
as `serialize_message` makes them (test_wire.py); they differ from its bytes only in the
alignment padding, which a wire zeroes and rclpy leaves as it finds it in memory.
"""

import numpy as np

from space_id_common.timebase import split

ENCAPSULATION = 4  # CDR's header: the fields' alignment counts from after it
_PRIMITIVES = {'boolean': '?', 'octet': 'u1', 'char': 'u1', 'uint8': 'u1', 'int8': 'i1',
               'uint16': '<u2', 'int16': '<i2', 'uint32': '<u4', 'int32': '<i4',
               'uint64': '<u8', 'int64': '<i8', 'float': '<f4', 'double': '<f8'}


def _align(offset: int, size: int) -> int:
    body = offset - ENCAPSULATION
    return offset + (-body) % min(size, 8)


def _element(kind: str) -> tuple[str, bool, int | None]:
    """(element type, whether an array, its fixed length or None for a sequence)."""
    if kind.startswith('sequence<'):
        return kind[len('sequence<'):-1].split(', ')[0], True, None
    if kind.endswith(']') and '[' in kind:
        name, count = kind[:-1].split('[')
        return name, True, int(count)
    return kind, False, 1


def _layout(msg, offset: int, prefix: str, out: dict, covered: list) -> int:
    """Record (offset, dtype, count) of every numeric field of `msg` from `offset` into
    `out` by dotted path, and the byte ranges of everything else serialised (lengths and
    strings) in `covered`; returns the offset after the message."""
    for name, kind in type(msg).get_fields_and_field_types().items():
        value, path = getattr(msg, name), prefix + name
        element, array, count = _element(kind)
        if count is None:  # a sequence: its length first
            offset = _align(offset, 4) + 4
            covered.append((offset - 4, offset))
            count = len(value)
        items = list(value) if array else [value]
        if element in _PRIMITIVES:
            dtype = np.dtype(_PRIMITIVES[element])
            if count:  # (an empty sequence's elements are not aligned)
                offset = _align(offset, dtype.itemsize)
            out[path] = (offset, dtype, count)
            offset += dtype.itemsize * count
        elif element.startswith('wstring'):
            raise ValueError(f'{path}: wstring fields are not supported')
        elif element.startswith('string'):
            for text in items:
                start = _align(offset, 4)
                offset = start + 4 + len(text.encode()) + 1
                covered.append((start, offset))
        else:  # nested messages
            for i, item in enumerate(items):
                offset = _layout(item, offset, f'{path}.{i}.' if array else f'{path}.', out,
                                 covered)
    return offset


def _value(msg, path: str):
    for part in path.split('.'):
        msg = msg[int(part)] if part.isdigit() else getattr(msg, part)
    return msg


class Wire:
    """A message's CDR bytes, its numbers rewritten in place (`view`), published as bytes
    (`data`). The layout (string contents, array lengths) is the prototype's."""

    def __init__(self, prototype, stamp: str = 'header.stamp') -> None:
        """`stamp`: the path of the builtin_interfaces/Time that `stamp` sets (if any)."""
        from rclpy.serialization import serialize_message  # (the module imports without ROS)

        self.type = type(prototype)
        self._bytes = bytearray(serialize_message(prototype))
        self._fields: dict[str, tuple] = {}
        covered = [(0, ENCAPSULATION)]
        end = _layout(prototype, ENCAPSULATION, '', self._fields, covered)
        if not 0 <= len(self._bytes) - end <= 8:  # (rclpy's buffer may run a few bytes on)
            raise ValueError(f'{self.type.__name__}: a layout of {end} bytes, serialised '
                             f'{len(self._bytes)}')
        # the alignment padding (and the end of the buffer) is left as it was in memory by
        # the serialiser: zeroed, so that the bytes are the same in every run and process
        used = np.zeros(len(self._bytes), bool)
        for start, stop in covered:
            used[start:stop] = True
        for offset, dtype, count in self._fields.values():
            used[offset:offset + dtype.itemsize * count] = True
        buffer = np.frombuffer(self._bytes, np.uint8)
        buffer[~used] = 0
        for path in self._fields:
            read, expected = self.view(path), np.atleast_1d(np.asarray(_value(prototype,
                                                                               path)))
            if not np.array_equal(read, expected.astype(read.dtype)):
                raise ValueError(f'{self.type.__name__}.{path}: not where the layout puts it')
        # the stamp's seconds (int32) and nanoseconds (uint32, < 1e9) are adjacent
        self._stamp = None
        if f'{stamp}.sec' in self._fields:
            offset = self._fields[f'{stamp}.sec'][0]
            if self._fields[f'{stamp}.nanosec'][0] != offset + 4:
                raise ValueError(f'{self.type.__name__}.{stamp}: not a builtin Time')
            self._stamp = np.frombuffer(self._bytes, '<i4', 2, offset)

    def view(self, path: str, count: int | None = None) -> np.ndarray:
        """The bytes of the numeric field `path` as an array to write into; with `count`,
        that many values from it on (the fields after it must follow it at once, of its
        type: e.g. a position's x, y, z then an orientation's x, y, z, w)."""
        try:
            offset, dtype, items = self._fields[path]
        except KeyError:
            raise KeyError(f'{self.type.__name__} has no numeric field {path!r}') from None
        if count is not None:
            end = offset
            for start, kind, n in sorted(self._fields.values(), key=lambda f: f[0]):
                if start < offset:
                    continue
                if start != end or kind != dtype:
                    break
                end = start + n * dtype.itemsize
            if (end - offset) // dtype.itemsize < count:
                raise ValueError(f'{self.type.__name__}.{path}: fewer than {count} adjacent '
                                 f'values')
            items = count
        return np.frombuffer(self._bytes, dtype, items, offset)

    def stamp(self, ns: int) -> None:
        """Set the stamp (integer nanoseconds)."""
        if self._stamp is None:
            raise KeyError(f'{self.type.__name__} has no stamp field')
        self._stamp[:] = split(ns)

    def data(self) -> bytes:
        """The serialised message as it stands."""
        return bytes(self._bytes)


__all__ = ['Wire']
