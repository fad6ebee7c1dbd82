"""Shared pieces of every log message: the strict base model, finite JSON objects, and grids.

Every message is a pydantic model with ``extra="forbid"``, non-finite floats rejected (JSON has
no NaN, and writing ``null`` instead would silently change the data) and a ``schema_version``.
Grids travel as base64 little-endian float32 with their shape (:class:`Grid2D`), decoded on
demand so that reading a recording stays cheap.
"""

from __future__ import annotations

import binascii
import math
from typing import Annotated, Any, ClassVar, Literal, Self

import numpy as np
import pybase64
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    model_validator,
)

_DTYPES: dict[str, str] = {"float32": "<f4", "float64": "<f8"}


def _plain_json(value: Any) -> bool:
    """Whether ``value`` is finite, plain JSON: one walk with no paths built (the common case)."""
    stack = [value]
    isfinite = math.isfinite
    while stack:
        v = stack.pop()
        t = type(v)
        if t is str or t is int or t is bool or v is None:
            continue
        if t is float:
            if not isfinite(v):
                return False
        elif t is dict:
            for key in v:
                if type(key) is not str:
                    return False
            stack.extend(v.values())
        elif t is list or t is tuple:
            stack.extend(v)
        else:
            return False  # a subclass or another type: the full check decides
    return True


def _check_json_value(value: Any, path: str) -> None:
    """Raise ValueError (naming the path) unless ``value`` is finite, plain JSON."""
    if _plain_json(value):
        return
    _explain_json_value(value, path)


def _explain_json_value(value: Any, path: str) -> None:
    """The full check, which names the first offending path."""
    if value is None or isinstance(value, (bool, str, int)):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{path}: non-finite number {value!r}")
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise ValueError(f"{path}: key {key!r} is not a string")
            _explain_json_value(item, f"{path}.{key}" if path else key)
        return
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _explain_json_value(item, f"{path}[{i}]")
        return
    raise ValueError(f"{path or 'value'}: {type(value).__name__} is not a JSON value")


def _finite_json_object(value: dict[str, Any]) -> dict[str, Any]:
    _check_json_value(value, "")
    return value


JsonObject = Annotated[dict[str, Any], AfterValidator(_finite_json_object)]
"""A free-form JSON object (string keys) whose numbers are all finite."""


class LogModel(BaseModel):
    """Base of every missionlog message and sub-record: strict, immutable, finite."""

    # a non-finite number that slips past validation (model_construct, a mutated list) is
    # written as a bare NaN/Infinity, never as null, and the writer refuses it (see writer.py)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, ser_json_inf_nan="constants")


class Message(LogModel):
    """Base of the top-level messages: carries ``schema_version``, which must be the current one.

    A model moving to version 2 sets ``SCHEMA_VERSION = 2`` and ``schema_version: Literal[2] = 2``
    and registers an upcaster from 1 (missionlog.log.upcast); older payloads are upcast before
    they are validated.
    """

    SCHEMA_VERSION: ClassVar[int] = 1
    schema_version: Literal[1] = 1


class Grid2D(LogModel):
    """A (rows, cols) array as base64 little-endian float32 (or float64), row-major.

    Build with :meth:`from_numpy`, read with :meth:`to_numpy` (decoded once, then cached).
    Non-finite values are rejected when building; on reading only the size is checked.
    """

    shape: tuple[Annotated[int, Field(ge=0)], Annotated[int, Field(ge=0)]]
    dtype: Literal["float32", "float64"] = "float32"
    data_b64: str
    _array: np.ndarray | None = PrivateAttr(default=None)  # decoded values, filled on first use

    @model_validator(mode="after")
    def _size_matches_shape(self) -> Self:
        n_bytes = self.shape[0] * self.shape[1] * (4 if self.dtype == "float32" else 8)
        expected = 4 * ((n_bytes + 2) // 3)
        if len(self.data_b64) != expected:
            raise ValueError(
                f"data_b64: {len(self.data_b64)} base64 characters, expected {expected} for shape "
                f"{list(self.shape)} {self.dtype}"
            )
        return self

    @classmethod
    def from_numpy(cls, array: np.ndarray, *, dtype: Literal["float32", "float64"] = "float32") -> Grid2D:
        """Encode a 2-D array; ValueError if it is not 2-D or has non-finite values (after the cast)."""
        arr = np.asarray(array)
        if arr.ndim != 2:
            raise ValueError(f"data: grid must be 2-D, got shape {arr.shape}")
        with np.errstate(over="ignore", invalid="ignore"):  # overflow to inf is caught just below
            enc = np.ascontiguousarray(arr, dtype=_DTYPES[dtype])
        if not np.isfinite(enc).all():
            bad = np.argwhere(~np.isfinite(enc))[0]
            raise ValueError(f"data: non-finite value at cell ({bad[0]}, {bad[1]}) (as {dtype})")
        data = pybase64.b64encode_as_string(enc)
        grid = cls(shape=(int(arr.shape[0]), int(arr.shape[1])), dtype=dtype, data_b64=data)
        enc.flags.writeable = False
        grid._array = enc
        return grid

    def to_numpy(self) -> np.ndarray:
        """The (rows, cols) array (read-only, float32 or float64 as stored), decoded on first call."""
        cached = self._array
        if cached is None:
            try:
                raw = pybase64.b64decode(self.data_b64, validate=True)
            except binascii.Error as exc:
                raise ValueError(f"data_b64: not valid base64 ({exc})") from None
            cached = np.frombuffer(raw, dtype=_DTYPES[self.dtype]).reshape(self.shape)
            self._array = cached
        return cached

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Grid2D):
            return NotImplemented
        return (self.shape, self.dtype, self.data_b64) == (other.shape, other.dtype, other.data_b64)

    def __hash__(self) -> int:
        return hash((self.shape, self.dtype, self.data_b64))
