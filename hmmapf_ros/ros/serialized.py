"""Messages published as serialised bytes written in place: no per-element Python per set.

A message whose layout stays the same from one publish to the next (the same frame names, the
same number of markers and points) serialises to the same bytes except where its numbers sit.
:class:`SerializedTemplate` serialises such a message once, with distinct marker values (drawn
from a seeded generator) in the fields that change, finds where each marker value landed in the
bytes, and from then on writes a set's numbers there with one numpy assignment per group of
fields. A publisher sends the bytes as they are (``Publisher.publish(bytes)``), so neither
rclpy's message objects nor their conversion to C run per set. The message built the ordinary
way stays the reference: test/ros/test_ros_outputs.py holds the two equal.
"""

import numpy as np

from hmmapf_ros.errors import ConfigError, HmmapfError

#: Slot kinds: CDR's float64, int32 and uint32.
KINDS = ('f8', 'i4', 'u4')


def _markers(rng, kind, size):
    """``size`` distinct marker values of a kind, none of them 0 or a round number."""
    if kind == 'f8':
        values = rng.uniform(1.0, 2.0, size) * rng.choice((-1.0, 1.0), size) * 977.0
    elif kind == 'i4':
        values = rng.integers(1 << 24, (1 << 31) - 1, size)
    else:
        values = rng.integers(1 << 24, 999_999_999, size)
    return values


class SerializedTemplate:
    """A message's serialised bytes with named groups of numeric fields written per publish.

    Parameters
    ----------
    build : callable
        ``build(**values) -> message``: the message of the given values, built the ordinary
        way (rclpy message objects); called here only, with marker values.
    slots : dict
        name -> (shape, kind): each group of fields ``build`` takes, its array shape and
        kind (``'f8'`` float64, ``'i4'`` int32, ``'u4'`` uint32, as the message fields are).
    seed : int
        Seed of the marker values.

    Raises
    ------
    HmmapfError
        When a marker value cannot be found exactly once in the bytes (four attempts with
        fresh values), e.g. because ``build`` does not put every value into the message.
    """

    def __init__(self, build, slots, seed=0):
        from rclpy.serialization import serialize_message
        for name, (shape, kind) in slots.items():
            if kind not in KINDS:
                raise ConfigError(f'slot {name}: kind must be one of {KINDS}, got {kind!r}')
        rng = np.random.default_rng(seed)
        for _attempt in range(4):
            values = {}
            for kind in KINDS:
                names = [n for n, (_, k) in slots.items() if k == kind]
                sizes = [int(np.prod(slots[n][0], dtype=int)) for n in names]
                drawn = _markers(rng, kind, sum(sizes))
                if np.unique(drawn).size != drawn.size:
                    continue
                for n, part in zip(names, np.split(drawn, np.cumsum(sizes)[:-1])):
                    values[n] = part.reshape(slots[n][0])
            if len(values) != len(slots):
                continue
            data = serialize_message(build(**values))
            located = self._locate(data, slots, values)
            if located is not None:
                break
        else:
            raise HmmapfError('cannot lay out the message: its marker values are not each '
                              'found once in the serialised bytes')
        self._buffer = np.frombuffer(bytearray(data), dtype=np.uint8)
        self._slots = located
        self.size = len(data)

    @staticmethod
    def _locate(data, slots, values):
        # CDR's encapsulation header: the second byte's low bit says little endian.
        order = '<' if data[1] & 1 else '>'
        located = {}
        for name, (shape, kind) in slots.items():
            dtype = np.dtype(kind).newbyteorder(order)
            offsets = []
            for value in np.asarray(values[name], dtype=dtype).reshape(-1):
                pattern = value.tobytes()
                first = data.find(pattern)
                if first < 0 or data.find(pattern, first + 1) >= 0:
                    return None
                offsets.append(first)
            index = (np.asarray(offsets, dtype=np.intp)[:, None]
                     + np.arange(dtype.itemsize)).reshape(-1)
            located[name] = (tuple(shape), dtype, index)
        return located

    def fill(self, **values):
        """The message's bytes with the given values written into their fields.

        Parameters
        ----------
        **values : array_like
            One array per slot, of the slot's shape (converted to its kind).

        Returns
        -------
        bytes
            The serialised message, for ``Publisher.publish``.

        Raises
        ------
        ConfigError
            For a missing slot or an array of the wrong shape.
        """
        buffer = self._buffer
        for name, (shape, dtype, index) in self._slots.items():
            if name not in values:
                raise ConfigError(f'no values for slot {name!r}')
            array = np.asarray(values[name], dtype=dtype)
            if array.shape != shape:
                raise ConfigError(f'slot {name!r} needs shape {shape}, got {array.shape}')
            buffer[index] = array.reshape(-1).view(np.uint8)
        return buffer.tobytes()
