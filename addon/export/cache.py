"""A small least-recently-used cache, shared by the texture and xatlas caches."""
from collections import OrderedDict


class LruCache:
    """At most ``capacity`` values, the least recently used dropped first.
    A key of None is never stored (nothing to identify the value by)."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self._items = OrderedDict()
        self.hits = self.misses = 0

    def get(self, key):
        if key is None or key not in self._items:
            return None
        self._items.move_to_end(key)
        self.hits += 1
        return self._items[key]

    def put(self, key, value):
        self.misses += 1
        if key is None:
            return
        self._items[key] = value
        self._items.move_to_end(key)
        while len(self._items) > self.capacity:
            self._items.popitem(last=False)

    def clear(self):
        self._items.clear()
        self.hits = self.misses = 0

    def __len__(self):
        return len(self._items)
