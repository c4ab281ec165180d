"""Raw readers: a file on disk -> numpy arrays, with errors naming the file (no scoring, no geometry).

Every format module reads through these, so an unreadable ``.npy``, ``.npz`` or image reads the same way,
with the same message, whether it is the scoremap itself, a mask or a nav2 ``scores:`` file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .validation import LoaderError, require_file

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".pgm", ".bmp")


def _imread_quiet(path: Path, multi: bool) -> Any:
    """OpenCV logs its own decoder errors to stderr; we raise a clear one instead, so silence it."""
    import cv2

    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        if multi:
            ok, pages = cv2.imreadmulti(str(path), flags=cv2.IMREAD_UNCHANGED)
            return list(pages) if ok else None
        return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        return None
    finally:
        cv2.utils.logging.setLogLevel(level)


def read_image_bands(path: str | Path) -> list[np.ndarray]:
    """The bands of an image file in file order (R, G, B[, A] for colour images), image row 0 = north.

    OpenCV returns colour as BGR(A); it is reordered here so that band ``b0`` is the file's first band.
    A multi-page TIFF whose pages are single-band images of one size is read as one band per page (how
    multispectral stacks are stored, since OpenCV reads at most 4 interleaved channels).
    """
    p = Path(path)
    require_file(p, "image")
    img = _imread_quiet(p, multi=False)
    if p.suffix.lower() in (".tif", ".tiff"):
        pages = _imread_quiet(p, multi=True)
        if pages is not None and len(pages) > 1:
            if any(pg.ndim != 2 for pg in pages) or len({pg.shape for pg in pages}) != 1:
                raise LoaderError(
                    f"{p}: multi-page TIFF pages must be single-band images of one size, got "
                    f"{[pg.shape for pg in pages]}"
                )
            return [np.asarray(pg) for pg in pages]
    if img is None:
        raise LoaderError(
            f"{p}: cannot be read as an image by OpenCV (not an image, corrupt, or an unsupported layout such "
            "as a TIFF with more than 4 interleaved bands: store one band per page)"
        )
    img = np.asarray(img)
    if img.ndim == 2:
        return [img]
    n = img.shape[2]
    if n == 1:
        return [img[:, :, 0]]
    if n in (3, 4):
        order = [2, 1, 0] + ([3] if n == 4 else [])
        return [img[:, :, i] for i in order]
    return [img[:, :, i] for i in range(n)]


def read_npy(path: Path) -> np.ndarray:
    """A plain numeric ``.npy`` array (no pickles); an ``.npz`` under the wrong name is named as such."""
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise LoaderError(f"{path}: not a plain numeric .npy array ({exc})") from None
    except Exception as exc:  # noqa: BLE001 - a corrupt header fails in numpy's parser (SyntaxError, EOFError, ...)
        raise LoaderError(f"{path}: cannot be read as .npy ({type(exc).__name__}: {exc})") from None
    if isinstance(arr, np.lib.npyio.NpzFile):
        arr.close()
        raise LoaderError(f"{path}: holds an .npz archive, not an .npy array: rename it to .npz")
    return np.asarray(arr)


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` archive (no pickles); a lone ``.npy`` under the wrong name is named as such."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise LoaderError(
                    f"{path}: holds a single .npy array, not an .npz archive: rename it to .npy"
                )
            return {k: data[k] for k in data.files}
    except LoaderError:
        raise
    except Exception as exc:  # noqa: BLE001 - zipfile/pickle errors vary; all mean "unreadable archive"
        raise LoaderError(
            f"{path}: cannot be read as an .npz archive ({type(exc).__name__}: {exc})"
        ) from None


def read_mask(path: Path, shape: tuple[int, int], src: str) -> np.ndarray:
    """A navigability mask from .npy (grid order) or an image (north-up, flipped): non-zero = navigable."""
    require_file(path, "mask")
    if path.suffix.lower() == ".npy":
        mask = read_npy(path)
    elif path.suffix.lower() in IMAGE_EXTENSIONS:
        bands = read_image_bands(path)
        mask = np.flipud(bands[0])
    else:
        raise LoaderError(
            f"{src}: mask {path} must be a .npy array or an image ({', '.join(IMAGE_EXTENSIONS)})"
        )
    if mask.shape != tuple(shape):
        raise LoaderError(f"{src}: mask {path} has shape {mask.shape}, the scores have shape {tuple(shape)}")
    return np.asarray(mask) != 0

