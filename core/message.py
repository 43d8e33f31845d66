"""Typed messages: pydantic models with numpy array fields and a stable type name.

A message type is a subclass of :class:`Message` with a ``__type_name__`` such as
``"sojourn/LaserScan"``. The name, not the Python path, is what travels on the wire and into
recordings, so a class can move between modules without breaking old data.

Array fields are declared with :func:`Array`; they hold ``numpy.ndarray`` values whose dtype
and rank are checked on construction and on receipt.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict
from pydantic_core import core_schema

_REGISTRY: dict[str, type["Message"]] = {}
# Context keys through which the wire codec moves arrays past pydantic's JSON (see codec.py).
WIRE_ARRAYS_IN, WIRE_ARRAYS_OUT = "sojourn.arrays_in", "sojourn.arrays_out"


class ArraySpec:
    """Validation of one array field: dtype (None = any numeric) and shape (None = any size)."""

    def __init__(self, dtype: str | None, shape: tuple[int | None, ...]):
        self.dtype = np.dtype(dtype) if dtype is not None else None
        self.shape = shape
        self._fixed = [(i, d) for i, d in enumerate(shape) if d is not None]

    def validate(self, value: Any) -> np.ndarray:
        # Fast path, the common case on receipt: already an array of the right dtype and rank.
        if (isinstance(value, np.ndarray) and value.ndim == len(self.shape)
                and (value.dtype == self.dtype if self.dtype is not None else value.dtype.kind in "biuf")
                and all(value.shape[i] == d for i, d in self._fixed)):
            return value
        arr = value if isinstance(value, np.ndarray) else np.asarray(value)
        if self.dtype is not None and arr.dtype != self.dtype:
            # Lists arrive as float64/int64 and empty lists as float64; accept any cast that
            # stays within the kind (float64 -> float32) but never float -> int or str -> float.
            if arr.size and not np.can_cast(arr.dtype, self.dtype, "same_kind"):
                raise ValueError(f"expected dtype {self.dtype}, got {arr.dtype}")
            arr = arr.astype(self.dtype)
        elif self.dtype is None and arr.dtype.kind not in "biuf":
            raise ValueError(f"expected a numeric array, got dtype {arr.dtype}")
        if arr.ndim != len(self.shape) or any(
            want is not None and want != got for want, got in zip(self.shape, arr.shape)
        ):
            want = "×".join("N" if d is None else str(d) for d in self.shape)
            raise ValueError(f"expected shape ({want}), got {arr.shape}")
        return arr

    def _validate(self, value: Any, info: core_schema.ValidationInfo) -> np.ndarray:
        # The wire codec passes decoded arrays out of band and leaves {"$nd": i} in the JSON.
        if isinstance(value, dict) and info.context is not None and WIRE_ARRAYS_IN in info.context:
            try:
                value = info.context[WIRE_ARRAYS_IN][value["$nd"]]
            except (KeyError, IndexError, TypeError):
                raise ValueError("bad array reference") from None
        return self.validate(value)

    @staticmethod
    def _serialize(arr: np.ndarray, info: core_schema.SerializationInfo) -> Any:
        if not info.mode_is_json():
            return arr
        if info.context is not None and WIRE_ARRAYS_OUT in info.context:
            out = info.context[WIRE_ARRAYS_OUT]
            out.append(np.ascontiguousarray(arr))
            return {"$nd": len(out) - 1}
        return arr.tolist()

    def json_schema(self) -> dict[str, Any]:
        kind = self.dtype.kind if self.dtype is not None else "f"
        schema: dict[str, Any] = {"type": "integer" if kind in "biu" else "number"}
        for dim in reversed(self.shape):
            schema = {"type": "array", "items": schema}
            if dim is not None:
                schema["minItems"] = schema["maxItems"] = dim
        schema["x-dtype"] = str(self.dtype) if self.dtype is not None else "numeric"
        return schema

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> core_schema.CoreSchema:
        return core_schema.with_info_plain_validator_function(
            self._validate,
            serialization=core_schema.plain_serializer_function_ser_schema(self._serialize, info_arg=True),
        )

    def __get_pydantic_json_schema__(self, schema: Any, handler: Any) -> dict[str, Any]:
        return self.json_schema()


def Array(dtype: str | None, *shape: int | None) -> Any:
    """A numpy array field: ``ranges: Array("float32", None)`` is a float32 vector of any length,
    ``k: Array("float64", 3, 3)`` a 3×3 matrix. ``dtype=None`` admits any numeric dtype."""
    return Annotated[np.ndarray, ArraySpec(dtype, shape or (None,))]


class Message(BaseModel):
    """Base of every sojourn message type."""

    # NaN and inf are legal readings (a beam with no return): keep them in JSON as constants.
    model_config = ConfigDict(extra="forbid", ser_json_inf_nan="constants")
    __type_name__: ClassVar[str] = ""

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        name = cls.__dict__.get("__type_name__")
        if not name:
            raise TypeError(f"{cls.__qualname__} needs a __type_name__ such as 'pkg/{cls.__name__}'")
        other = _REGISTRY.get(name)
        if other is not None and (other.__module__, other.__qualname__) != (cls.__module__, cls.__qualname__):
            raise TypeError(f"message type name {name!r} is taken by {other.__module__}.{other.__qualname__}")
        _REGISTRY[name] = cls

    def __eq__(self, other: object) -> bool:
        # BaseModel's __eq__ compares numpy arrays with ==, which is ambiguous; compare by value.
        if type(other) is not type(self):
            return NotImplemented
        return all(_equal(getattr(self, f), getattr(other, f)) for f in type(self).model_fields)

    __hash__ = None  # type: ignore[assignment]


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    return a == b


def message_type(name: str) -> type[Message]:
    """The message class registered under ``name``; raises KeyError naming the known types."""
    _load_types()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown message type {name!r}; known: {', '.join(sorted(_REGISTRY))}") from None


def message_types() -> dict[str, type[Message]]:
    _load_types()
    return dict(sorted(_REGISTRY.items()))


_loaded = False


def _load_types() -> None:
    """Import the standard types and every module a package lists in the ``sojourn.messages``
    entry-point group, so that any process (a recorder, `topic echo`) knows them by name."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    import logging
    from importlib.metadata import entry_points

    import sojourn.schemas  # noqa: F401  (registers the standard types on import)
    for ep in entry_points(group="sojourn.messages"):
        try:
            ep.load()
        except Exception as e:  # a broken third-party package must not hide the other types
            logging.getLogger("sojourn.message").warning("cannot load message types %s (%s): %s", ep.name, ep.value, e)
