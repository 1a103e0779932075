"""User map and elevation files: reading and checking (SPEC 9: "users can bring their own").

Formats
-------
* ``.npy``: a 2-D grid ``(G1, G2)`` or a 3-D stack ``(N, G1, G2)``.
* ``.npz``: every array is a map (2-D) or a stack (3-D), concatenated in the archive's key order.
* text (``.csv``, ``.txt``, ``.dat``, ``.tsv``): one 2-D grid per file, read by ``np.loadtxt``;
  the delimiter is a comma if the file contains one, else whitespace. Lines starting with ``#``
  are comments. Missing cells must be written ``nan``.

Orientation: arrays and text files are read in the project's ij convention, i.e. the file's row
``i`` (axis 0) is grid index ``i`` along ``x1`` (east) and its column ``j`` is the index along
``x2`` (north). A north-up raster (row 0 = north) is converted with ``np.flipud(z).T``, or with
``load_elevation(..., layout="raster")``; GeoTIFFs are always converted from their transform.

NaN cells (common at raster borders) are never propagated: in maps they are set to 0 (no
interest) and in elevations filled with the nearest valid cell's value, each with a
``warnings.warn`` naming the file and the count.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from scipy import ndimage

from ergosense.core.validation import check_maps
from ergosense.maps.dem import DEM, METRES_PER_DEGREE, check_cell, check_elevation

__all__ = ["MAP_EXTENSIONS", "load_elevation", "load_maps"]

_TEXT = (".csv", ".txt", ".dat", ".tsv")
_GEOTIFF = (".tif", ".tiff")
#: File extensions :func:`load_maps` reads.
MAP_EXTENSIONS: tuple[str, ...] = (".npy", ".npz", *_TEXT)


def as_paths(paths_or_path) -> list[Path]:
    if isinstance(paths_or_path, (str, os.PathLike)):
        return [Path(paths_or_path)]
    if not isinstance(paths_or_path, Iterable):
        raise TypeError(f"expected a path or an iterable of paths, got {paths_or_path!r}")
    paths = [Path(p) for p in paths_or_path]
    if not paths:
        raise ValueError("no map files given; expected at least one path")
    return paths


def _check_file(path: Path) -> None:
    if not path.exists():
        raise FileNotFoundError(f"map file not found: {path}")
    if not path.is_file():
        raise ValueError(f"{path} is not a file")


def _read_text(path: Path) -> np.ndarray:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {path} as a text grid: {exc}") from exc
    delimiter = "," if "," in text else None
    try:
        arr = np.loadtxt(path, delimiter=delimiter, ndmin=2, dtype=np.float64)
    except ValueError as exc:
        kind = "comma-separated" if delimiter else "whitespace-separated"
        # numpy's own hint ("use `usecols` ...") names an option a map file cannot pass
        reason = str(exc).split("; use `usecols`")[0]
        raise ValueError(f"{path} is not a {kind} numeric grid: {reason} (expected the same "
                         "number of values on every row)" if "columns changed" in reason else
                         f"{path} is not a {kind} numeric grid: {reason}") from exc
    if arr.size == 0:
        raise ValueError(f"{path} contains no numbers; expected a 2-D grid")
    return arr


def _read_arrays(path: Path) -> list[tuple[str, str | None, np.ndarray]]:
    """The arrays in ``path`` as ``(label, key, array)``, in file order (``key``: the ``.npz``
    array name, else ``None``)."""
    _check_file(path)
    ext = path.suffix.lower()
    if ext == ".npy":
        with open(path, "rb") as fh:
            if fh.read(6) != b"\x93NUMPY":  # else numpy reads it as a pickle and says so
                raise ValueError(f"cannot read {path} as .npy: it is not a NumPy .npy file "
                                 "(no .npy header); a text grid is read from .csv or .txt")
        try:
            return [(str(path), None, np.load(path, allow_pickle=False))]
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"cannot read {path} as .npy: {exc}") from exc
    if ext == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                items = [(f"{path}[{key!r}]", key, data[key]) for key in data.files]
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"cannot read {path} as .npz: {exc}") from exc
        if not items:
            raise ValueError(f"{path} contains no arrays; expected one map per array")
        return items
    if ext in _TEXT:
        return [(str(path), None, _read_text(path))]
    raise ValueError(
        f"unknown map file extension {path.suffix!r} for {path}; expected one of "
        f"{', '.join(MAP_EXTENSIONS)}"
    )


def _nan_to_zero(arr: np.ndarray, label: str) -> np.ndarray:
    nan = np.isnan(arr)
    if nan.any():
        warnings.warn(
            f"{label}: {int(nan.sum())} NaN cell(s) set to 0", RuntimeWarning, stacklevel=3
        )
        arr = np.where(nan, 0.0, arr)
    return arr


def _layer_names(path: Path, items: list[tuple[str | None, int]]) -> list[str]:
    """Names of the layers of one file; ``items`` holds ``(npz key or None, layer count)``.

    A file holding one layer is named by its stem (``maps/heat.npy`` -> ``heat``). Otherwise the
    ``.npz`` key is appended when the archive holds several arrays (``heat_day``), and a 1-based
    index when an array is a stack of several layers (``heat_1``, ``heat_day_2``).
    """
    if sum(n for _, n in items) == 1:
        return [path.stem]
    names = []
    for key, n in items:
        base = path.stem if key is None or len(items) == 1 else f"{path.stem}_{key}"
        names.extend([base] if n == 1 else [f"{base}_{k + 1}" for k in range(n)])
    return names


def load_maps(paths_or_path, *, return_names: bool = False):
    """Objective maps from one or several files, stacked in the given order.

    Args:
        paths_or_path: a path or an iterable of paths (``.npy``, ``.npz``, ``.csv``, ``.txt``,
            ``.dat``, ``.tsv``; see the module docstring for layouts and orientation).
        return_names: also return one name per map, from the file names (:func:`_layer_names`:
            the file's stem for a file with one map, suffixed by the ``.npz`` key and/or a
            1-based index for a file with several). Names may repeat across files.

    Returns:
        ``(N, G1, G2)`` float64 maps, validated by ``check_maps`` (finite, non-negative, each map
        with positive mass). NaN cells become 0 with a warning. With ``return_names`` the pair
        ``(maps, names)``, ``names`` a tuple of ``N`` strings.

    Raises:
        FileNotFoundError: a path does not exist.
        ValueError: unreadable or non-numeric file, unknown extension, an array that is not 2-D or
            3-D, maps of different grid shapes, negative values, inf, or an all-zero map.
    """
    maps: list[np.ndarray] = []
    labels: list[str] = []
    names: list[str] = []
    for path in as_paths(paths_or_path):
        counts: list[tuple[str | None, int]] = []
        for label, key, raw in _read_arrays(path):
            arr = np.asarray(raw)
            if np.issubdtype(arr.dtype, np.complexfloating):
                raise ValueError(f"{label} has complex dtype {arr.dtype}; expected real numbers")
            if arr.dtype == object or not (
                np.issubdtype(arr.dtype, np.number) or arr.dtype == bool
            ):
                raise ValueError(f"{label} has dtype {arr.dtype}; expected numbers")
            if arr.ndim not in (2, 3):
                raise ValueError(
                    f"{label} has shape {arr.shape}; expected a 2-D grid (G1, G2) or a 3-D stack "
                    "(N, G1, G2)"
                )
            arr = _nan_to_zero(arr.astype(np.float64), label)
            stack = arr[None] if arr.ndim == 2 else arr
            check_maps(stack, name=label, ndim=3)
            maps.extend(stack)
            labels.extend([label] * stack.shape[0])
            counts.append((key, stack.shape[0]))
        names.extend(_layer_names(path, counts))
    shapes = {m.shape for m in maps}
    if len(shapes) > 1:
        listing = "; ".join(f"{lab}: {m.shape}" for lab, m in zip(labels, maps, strict=True))
        raise ValueError(f"maps of one set must share a grid shape, got {listing}")
    stacked = check_maps(np.stack(maps), name="maps", ndim=3)
    return (stacked, tuple(names)) if return_names else stacked


def _fill_nan_nearest(z: np.ndarray, label: str) -> np.ndarray:
    nan = ~np.isfinite(z)
    if not nan.any():
        return z
    if nan.all():
        raise ValueError(f"{label} has no valid elevation (all cells NaN/nodata)")
    idx = ndimage.distance_transform_edt(nan, return_distances=False, return_indices=True)
    warnings.warn(
        f"{label}: {int(nan.sum())} NaN/nodata elevation cell(s) filled with the nearest valid "
        "value",
        RuntimeWarning,
        stacklevel=3,
    )
    return z[tuple(idx)]


def _raster_to_ij(z: np.ndarray) -> np.ndarray:
    """Row 0 = north, column 0 = west  ->  ``[i, j]`` with axis 0 east, axis 1 north."""
    return np.ascontiguousarray(z[::-1].T)


def _read_geotiff(path: Path, band: int) -> DEM:
    try:
        import rasterio
    except ImportError as exc:
        raise ImportError(
            f"reading GeoTIFF {path} needs the optional dependency rasterio: "
            "pip install ergosense[geotiff]"
        ) from exc
    try:
        with rasterio.open(path) as src:
            data = src.read(band, masked=True).astype(np.float64)
            t = src.transform
            crs = src.crs
    except Exception as exc:  # rasterio raises its own error classes
        raise ValueError(f"cannot read {path} as GeoTIFF: {exc}") from exc
    if t.b != 0 or t.d != 0:
        raise ValueError(f"{path} has a rotated transform {t}; expected a north-up grid")
    z = np.ma.filled(data, np.nan)
    if t.e > 0:  # south-up raster: make row 0 north
        z = z[::-1]
    if t.a < 0:  # east-to-west columns: make column 0 west
        z = z[:, ::-1]
    dx, dy = abs(t.a), abs(t.e)
    if crs is not None and crs.is_geographic:
        rows = z.shape[0]
        lat_mid = t.f + t.e * rows / 2.0
        dx *= METRES_PER_DEGREE * math.cos(math.radians(lat_mid))
        dy *= METRES_PER_DEGREE
    z = _fill_nan_nearest(z, str(path))
    return DEM(_raster_to_ij(z), dx, dy, str(path))


def load_elevation(
    path, dx: float | None = None, dy: float | None = None, *, layout: str = "ij", band: int = 1
) -> DEM:
    """An elevation model from a file, as a :class:`~ergosense.maps.dem.DEM` (ij convention).

    * ``.npy`` / ``.npz`` / text: a 2-D elevation grid in metres (for ``.npz`` the array named
      ``elevation``, else the only array). ``dx`` and ``dy`` (cell sizes in metres along the
      grid's east and north axes) are required. ``layout="ij"`` (default) reads the array in the
      project's convention (axis 0 east, axis 1 north); ``layout="raster"`` reads a north-up
      raster (row 0 = north, column 0 = west) and converts it with ``flipud(z).T``.
    * GeoTIFF (``.tif`` / ``.tiff``, needs ``pip install ergosense[geotiff]``): band ``band``,
      converted from raster order to ij using the transform; the cell size comes from the
      transform. If the CRS is geographic (degrees), it is converted to metres approximately:
      ``dx = |a| * METRES_PER_DEGREE * cos(lat_centre)``, ``dy = |e| * METRES_PER_DEGREE``.
      Otherwise the transform's units are taken as metres. ``dx``/``dy`` arguments are ignored.

    NaN or nodata cells are filled with the value of the nearest valid cell (a warning gives the
    count); a grid with no valid cell is an error.

    Raises:
        FileNotFoundError: missing file.
        ImportError: GeoTIFF without rasterio.
        ValueError: unknown extension, unreadable/non-numeric file, not a 2-D grid, missing or
            invalid ``dx``/``dy``.
    """
    path = Path(path)
    _check_file(path)
    ext = path.suffix.lower()
    if ext in _GEOTIFF:
        return _read_geotiff(path, band)
    if layout not in ("ij", "raster"):
        raise ValueError(f"layout must be 'ij' or 'raster', got {layout!r}")
    if ext == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                keys = list(data.files)
                if "elevation" in keys:
                    z = data["elevation"]
                elif len(keys) == 1:
                    z = data[keys[0]]
                else:
                    raise ValueError(
                        f"{path} holds arrays {keys}; expected one named 'elevation' or a single "
                        "array"
                    )
        except (OSError, EOFError) as exc:
            raise ValueError(f"cannot read {path} as .npz: {exc}") from exc
    elif ext in (".npy", *_TEXT):
        z = _read_arrays(path)[0][2]
    else:
        raise ValueError(
            f"unknown elevation file extension {path.suffix!r} for {path}; expected one of "
            f"{', '.join((*MAP_EXTENSIONS, *_GEOTIFF))}"
        )
    if dx is None or dy is None:
        raise ValueError(f"dx and dy (cell sizes in metres) are required to read {path}")
    dx, dy = check_cell(dx, "dx"), check_cell(dy, "dy")
    z = np.asarray(z)
    if z.dtype == object or not np.issubdtype(z.dtype, np.number):
        raise ValueError(f"{path} has dtype {z.dtype}; expected numeric elevations")
    if z.ndim != 2:
        raise ValueError(f"{path} has shape {z.shape}; expected a 2-D elevation grid")
    z = z.astype(np.float64)
    if np.isinf(z).any():
        raise ValueError(f"{path} contains inf elevations; expected finite values or NaN")
    z = _fill_nan_nearest(z, str(path))
    if layout == "raster":
        z = _raster_to_ij(z)
    return DEM(check_elevation(z, name=str(path)), dx, dy, str(path))
