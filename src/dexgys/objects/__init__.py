"""Objects: part-annotated procedural household objects, real-mesh loading, signed distance."""

from __future__ import annotations

from .asset import ObjectAsset
from .errors import ObjectError
from .generator import categories, make_object, object_id, object_name

__all__ = ["ObjectAsset", "ObjectError", "categories", "make_object", "load_object",
           "object_id", "object_name"]


def load_object(path_or_id, **kwargs):  # type: ignore[no-untyped-def]
    """Load an object from a mesh file, an OakInk-style folder + id, or a procedural id."""
    from .loaders import load_object as _load
    return _load(path_or_id, **kwargs)
