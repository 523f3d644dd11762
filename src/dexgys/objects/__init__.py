"""Objects: part-annotated procedural household objects, real-mesh loading, signed distance."""

from __future__ import annotations

from .asset import ObjectAsset
from .errors import ObjectError
from .generator import categories, make_object, object_id, object_name
from .loaders import load_object

__all__ = ["ObjectAsset", "ObjectError", "categories", "make_object", "load_object", "object_id", "object_name"]
