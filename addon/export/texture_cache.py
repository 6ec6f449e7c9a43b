r"""The texture cache: textures kept between renders, bounded in bytes.

Reading and mip-mapping an image costs far more than rendering a small frame,
so the textures of one render are kept for the next (an animation re-exports
every frame). What is kept, and for how long:

* **A byte budget**, least recently used dropped first. The default is
  ``min(4 GiB, RAM / 8)``, RAM being the machine's physical memory
  (``tessera.scene.physical_memory``; 1 GiB when the system does not say). A texture larger than
  the whole budget is used for its render and not kept. ``set_texture_budget``
  changes it (and trims at once); ``set_texture_budget(None)`` restores the
  default.
* **Nothing across a file load**: a ``load_pre`` handler empties the cache
  (new file, revert, File > New).
* **Nothing of a deleted image**: every entry belongs to an image, identified
  by ``name_full`` and ``session_uid`` (unique within a session, so a new
  image that takes a deleted one's name does not inherit its entries). At the
  start of every export, and on a depsgraph update that touched images,
  entries whose image is no longer in ``bpy.data.images`` are dropped.
* **Nothing added by a failed render**: the engine opens a ``render_scope()``
  around each render and commits it only when the render finished; a render
  that raised or was cancelled rolls back, dropping every entry it added
  (entries it merely reused stay).

The cache is used from Blender's render thread and from handlers on the main
thread, hence the lock.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Optional

import bpy
from bpy.app.handlers import persistent

from tessera.scene import physical_memory

GIB = 1 << 30
MAX_DEFAULT_BUDGET = 4 * GIB
FALLBACK_BUDGET = 1 * GIB


def default_budget() -> int:
    """min(4 GiB, RAM / 8); 1 GiB when the RAM is unknown."""
    ram = physical_memory()
    return min(MAX_DEFAULT_BUDGET, ram // 8) if ram else FALLBACK_BUDGET


def image_owner(image) -> tuple:
    """What identifies an image datablock within a session."""
    return image.name_full, image.session_uid


def live_image_owners() -> set:
    return {image_owner(image) for image in bpy.data.images}


class _Entry:
    __slots__ = ("value", "nbytes", "owner")

    def __init__(self, value, nbytes: int, owner):
        self.value, self.nbytes, self.owner = value, nbytes, owner


class RenderScope:
    """The entries added while a render runs; dropped unless the render commits.

    Use as ``with cache.render_scope():`` (commits on a normal exit, rolls back
    on an exception) or explicitly: ``scope = cache.begin()`` ... ``scope.commit()``
    when the render succeeded, and ``scope.close()`` in a ``finally`` (rolls back
    unless committed)."""

    def __init__(self, cache: "TextureCache"):
        self._cache = cache
        self.added: list = []
        self.open = True

    def commit(self):
        self._cache._end(self, keep=True)

    def rollback(self):
        self._cache._end(self, keep=False)

    def close(self):
        if self.open:
            self.rollback()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self.open:
            self._cache._end(self, keep=exc_type is None)
        return False


class TextureCache:
    """Values (textures) under keys, at most ``budget`` bytes, least recently used dropped first.
    A key of None is never stored. Every entry names its owner (an image, see image_owner)."""

    def __init__(self, budget: Optional[int] = None):
        self._lock = threading.RLock()
        self._items: OrderedDict = OrderedDict()
        self._scopes: list = []
        self._bytes = 0
        self._budget = default_budget() if budget is None else int(budget)
        self.hits = self.misses = 0

    @property
    def budget(self) -> int:
        return self._budget

    @property
    def nbytes(self) -> int:
        return self._bytes

    def set_budget(self, nbytes: Optional[int]):
        with self._lock:
            self._budget = default_budget() if nbytes is None else max(0, int(nbytes))
            self._trim()

    def get(self, key):
        with self._lock:
            entry = self._items.get(key) if key is not None else None
            if entry is None:
                self.misses += 1
                return None
            self._items.move_to_end(key)
            self.hits += 1
            return entry.value

    def put(self, key, value, nbytes: int, owner) -> bool:
        """Keep ``value``; False if it is not kept (no key, or larger than the whole budget)."""
        if key is None:
            return False
        with self._lock:
            self._drop(key)
            if nbytes > self._budget:
                return False
            self._items[key] = _Entry(value, int(nbytes), owner)
            self._bytes += int(nbytes)
            for scope in self._scopes:
                scope.added.append(key)
            self._trim()
            return True

    def keep_owners(self, live: set):
        """Drop every entry whose owner is not in ``live``."""
        with self._lock:
            for key in [k for k, e in self._items.items() if e.owner not in live]:
                self._drop(key)

    def drop_removed_images(self):
        """Drop the entries of images no longer in bpy.data.images."""
        if self._items:
            self.keep_owners(live_image_owners())

    def clear(self):
        with self._lock:
            self._items.clear()
            self._bytes = 0
            self.hits = self.misses = 0

    def begin(self) -> RenderScope:
        scope = RenderScope(self)
        with self._lock:
            self._scopes.append(scope)
        return scope

    render_scope = begin

    def _end(self, scope: RenderScope, keep: bool):
        with self._lock:
            if scope in self._scopes:
                self._scopes.remove(scope)
            scope.open = False
            if not keep:
                for key in scope.added:
                    self._drop(key)
            scope.added = []

    def _drop(self, key):
        entry = self._items.pop(key, None)
        if entry is not None:
            self._bytes -= entry.nbytes

    def _trim(self):
        while self._bytes > self._budget and self._items:
            _, entry = self._items.popitem(last=False)
            self._bytes -= entry.nbytes

    def __len__(self):
        return len(self._items)

    def __contains__(self, key):
        return key in self._items


# The textures of every export, across renders.
TEXTURES = TextureCache()


def set_texture_budget(nbytes: Optional[int]):
    """Bound the texture cache to ``nbytes`` (None: the default, min(4 GiB, RAM / 8))."""
    TEXTURES.set_budget(nbytes)


@persistent
def drop_textures_on_file_load(*_args):
    TEXTURES.clear()


@persistent
def drop_textures_of_removed_images(_scene=None, depsgraph=None):
    if depsgraph is None or depsgraph.id_type_updated("IMAGE"):
        TEXTURES.drop_removed_images()


_HANDLERS = (("load_pre", drop_textures_on_file_load),
             ("depsgraph_update_post", drop_textures_of_removed_images))


def _remove_handlers():
    # By name as well as identity: a reloaded add-on has new function objects.
    for list_name, handler in _HANDLERS:
        handlers = getattr(bpy.app.handlers, list_name)
        for h in list(handlers):
            if h is handler or (getattr(h, "__name__", None) == handler.__name__
                                and getattr(h, "__module__", None) == handler.__module__):
                handlers.remove(h)


def register_handlers():
    _remove_handlers()
    for list_name, handler in _HANDLERS:
        getattr(bpy.app.handlers, list_name).append(handler)


def unregister_handlers():
    _remove_handlers()
    TEXTURES.clear()
