"""What the VoxCAD file format says: layer encodings, defaults of absent tags, voxplore's tags.

Shared by the reader and the writer (specs/physics.md §2). A structure holds one `<Layer>` per z,
bottom first; inside a layer the position of voxel (x, y) is `x + nx·y`. Material layers are
bytes (one per position, 0 = empty, m = the m-th palette material) in one of the encodings
below; per-voxel value layers (`PhaseOffset`, voxplore's `CellId`) are comma-separated text.
"""

from __future__ import annotations

import base64
import binascii
import zlib
from typing import Literal

import numpy as np

from sim.errors import RobotFileError

Encoding = Literal["ZLIB", "BASE64", "ASCII_READABLE"]
"""The layer encodings the writer offers (the reader also takes QT_ZLIB and RAW_DATA)."""

READ_ENCODINGS = ("ASCII_READABLE", "BASE64", "ZLIB", "QT_ZLIB", "RAW_DATA")

# ASCII_READABLE writes material m as the character chr(48 + m): '0' is empty.
ASCII_OFFSET = 48
# The largest material index each writable encoding can hold (a byte; a Latin-1 character).
MAX_MATERIAL_INDEX = {"ZLIB": 255, "BASE64": 255, "ASCII_READABLE": 255 - ASCII_OFFSET}

# Defaults of absent tags, as VoxCAD's reader applies them (specs/physics.md §1.12), except the
# gravity and floor switches, which take the library's default (off). Unlike VoxCAD, these are
# also applied when the whole enclosing block (<Integration>, <Damping>) is absent.
DEFAULT_LATTICE_DIM_M = 0.001
DEFAULT_DT_FRACTION = 0.9
DEFAULT_BOND_DAMPING = 0.1
DEFAULT_COLLISION_DAMPING = 1.0
DEFAULT_GLOBAL_DAMPING = 1.0
DEFAULT_GRAVITY_M_S2 = -9.81
DEFAULT_TEMPERATURE_BASE_C = 25.0
DEFAULT_TEMPERATURE_PERIOD_S = 0.1
DEFAULT_COLOUR_RGBA = (0.5, 0.5, 0.5, 1.0)
DEFAULT_MATERIAL_NAME = "Default"

# Tags of voxplore's extensions (VoxCAD ignores unknown tags).
CELL_LAYER_TAG = "CellId"  # per-voxel cell index inside <Structure>; -1 or empty = passive
CELLS_TAG = "Cells"  # <Cells><Cell><Name>…</Name></Cell>…</Cells> inside <Structure>
GRAVITY_G_TAG = "GravityG"  # exact gravity in g inside <Gravity>, next to VoxCAD's GravAcc
# A time profile of an <FRegion>'s force and torque (`sim.description.LoadProfile`):
# <LoadProfile><Point><Time>s</Time><Factor>f</Factor></Point>… <SineAmplitude/>
# <SineFrequency/> (Hz) <SinePhase/> (rad)</LoadProfile>; VoxCAD applies the loads constant.
LOAD_PROFILE_TAG = "LoadProfile"
# evosoro's per-voxel factor on the temperature amplitude, a float layer inside <Structure>.
TEMPERATURE_AMPLITUDE_LAYER_TAG = "TempAmpDamp"
# A constant temperature above TempBase next to VoxCAD's wave, inside <Thermal> (°C); VoxCAD's
# own constant temperature is TempEnabled without VaryTempEnabled.
TEMPERATURE_OFFSET_TAG = "TempOffset"
# evosoro's start of actuation (s), inside <Simulator><StopCondition>.
TEMPERATURE_START_PATH = "StopCondition/InitCmTime"
# Per-material damping ratios inside <Mechanical>, overriding the global <Damping> block.
BOND_DAMPING_TAG, COLLISION_DAMPING_TAG, GLOBAL_DAMPING_TAG = (
    "BondDampingZ",
    "ColDampingZ",
    "SlowDampingZ",
)

# Largest grid the reader accepts (positions), so a hostile upload cannot exhaust memory; a
# caller (the service) may set a lower limit.
MAX_GRID_POSITIONS = 256**3

# The largest magnitude of an integer in a per-voxel layer (a cell id; a C int).
MAX_LAYER_INTEGER = 2**31 - 1


class VoxcadWarning(UserWarning):
    """A VoxCAD feature or quirk that the import changes, ignores or cannot simulate."""


def decode_material_layer(text: str | None, encoding: str, size: int, where: str) -> np.ndarray:
    """The `size` material indices of one `<Layer>` (int64), or RobotFileError naming `where`."""
    raw = (text or "").strip()
    try:
        if encoding == "ASCII_READABLE":
            values = np.frombuffer(raw.encode("latin-1"), dtype=np.uint8).astype(np.int64)
            values -= ASCII_OFFSET
        elif encoding == "RAW_DATA":
            values = np.frombuffer(raw.encode("latin-1"), dtype=np.uint8).astype(np.int64)
        elif encoding == "BASE64":
            values = _bytes(_base64(raw))
        elif encoding == "ZLIB":
            values = _bytes(_inflate(_base64(raw), size))
        elif encoding == "QT_ZLIB":
            values = _bytes(_qt_uncompress(_base64(raw), size))
        else:
            raise RobotFileError(
                f"{where}: unknown layer encoding Compression={encoding!r}; "
                f"expected one of {', '.join(READ_ENCODINGS)}"
            )
    except (UnicodeEncodeError, binascii.Error, zlib.error) as error:
        raise RobotFileError(f"{where}: not valid {encoding} data ({error})") from None
    if values.size != size:
        raise RobotFileError(
            f"{where}: decodes to {values.size} voxels, expected X_Voxels·Y_Voxels = {size}"
        )
    if values.min(initial=0) < 0:
        raise RobotFileError(f"{where}: holds a character below '0' (not ASCII_READABLE data)")
    return values


def encode_material_layer(values: np.ndarray, encoding: Encoding) -> str:
    """One layer of material indices (each 0..`MAX_MATERIAL_INDEX[encoding]`) as text."""
    data = np.asarray(values, dtype=np.uint8).tobytes()
    if encoding == "ASCII_READABLE":
        shifted = np.asarray(values, dtype=np.int64) + ASCII_OFFSET
        return shifted.astype(np.uint8).tobytes().decode("latin-1")
    if encoding == "BASE64":
        return base64.b64encode(data).decode("ascii")
    if encoding == "ZLIB":
        return base64.b64encode(zlib.compress(data)).decode("ascii")
    raise ValueError(f"encoding must be one of {', '.join(MAX_MATERIAL_INDEX)}, got {encoding!r}")


def decode_value_layer(
    text: str | None, size: int, where: str, *, integer: bool = False
) -> np.ndarray:
    """The `size` comma-separated values of a per-voxel layer (a trailing comma is allowed).

    Float layers need every value; an integer (cell) layer reads an empty entry as -1 (passive),
    and an empty layer as all passive.
    """
    entries = [entry.strip() for entry in (text or "").split(",")]
    if entries and entries[-1] == "":
        entries.pop()
    if integer and not entries:
        entries = [""] * size
    if len(entries) != size:
        raise RobotFileError(
            f"{where}: has {len(entries)} values, expected X_Voxels·Y_Voxels = {size}"
        )
    if integer:
        return np.array([_integer(entry, where) for entry in entries], dtype=np.int64)
    return np.array([_finite(entry, where) for entry in entries], dtype=np.float64)


def encode_value_layer(values: np.ndarray) -> str:
    """A per-voxel layer as comma-separated values (shortest exact float repr, or integers)."""
    array = np.asarray(values)
    if np.issubdtype(array.dtype, np.integer):
        return ", ".join(str(int(v)) for v in array)
    return ", ".join(repr(float(v)) for v in array)


def _integer(entry: str, where: str) -> int:
    if entry == "":
        return -1
    try:
        value = int(entry)
    except ValueError:  # also past Python's 4300-digit limit
        raise RobotFileError(f"{where}: value {entry[:40]!r} is not an integer") from None
    if abs(value) > MAX_LAYER_INTEGER:
        raise RobotFileError(f"{where}: value {entry[:40]!r} is beyond ±{MAX_LAYER_INTEGER}")
    return value


def _finite(entry: str, where: str) -> float:
    try:
        value = float(entry)
    except ValueError:
        raise RobotFileError(f"{where}: value {entry!r} is not a number") from None
    if not np.isfinite(value):
        raise RobotFileError(f"{where}: value {entry!r} is not finite")
    return value


def _bytes(data: bytes) -> np.ndarray:
    return np.frombuffer(data, dtype=np.uint8).astype(np.int64)


def _base64(text: str) -> bytes:
    return base64.b64decode("".join(text.split()), validate=True)


def _inflate(data: bytes, size: int) -> bytes:
    # Inflate at most one byte more than a layer needs: a length error, never a zip bomb.
    stream = zlib.decompressobj()
    inflated = stream.decompress(data, size + 1)
    if not stream.eof and len(inflated) <= size:
        raise zlib.error("the zlib stream is truncated")
    return inflated


def _qt_uncompress(data: bytes, size: int) -> bytes:
    """Qt's qCompress: a 4-byte big-endian length, then a zlib stream."""
    if len(data) < 4:
        raise zlib.error("shorter than Qt's 4-byte length prefix")
    declared = int.from_bytes(data[:4], "big")
    inflated = _inflate(data[4:], size)
    if declared != len(inflated):
        raise zlib.error(f"Qt length prefix says {declared} bytes, the stream has {len(inflated)}")
    return inflated


# A box edge that lies on a voxel face (within this many voxel sizes) does not touch that voxel.
REGION_TOLERANCE_VOXELS = 1e-6


def box_region(
    corner_fraction: np.ndarray, size_fraction: np.ndarray, shape: tuple[int, int, int]
) -> np.ndarray:
    """The grid positions (bool, `shape`) whose voxel cube overlaps an `<FRegion>` box.

    The box is given as VoxCAD does, in fractions of the workspace: voxel i along an axis of n
    positions occupies [i/n, (i+1)/n] of it.
    """
    axes = []
    for corner, size, count in zip(corner_fraction, size_fraction, shape, strict=True):
        low, high = sorted((corner * count, (corner + size) * count))
        index = np.arange(count)
        axes.append(
            (index + 1 > low + REGION_TOLERANCE_VOXELS) & (index < high - REGION_TOLERANCE_VOXELS)
        )
    return axes[0][:, None, None] & axes[1][None, :, None] & axes[2][None, None, :]


def layers_of(grid: np.ndarray) -> np.ndarray:
    """A (nx, ny, nz) grid as nz layers (nz, nx·ny), the position of (x, y) being x + nx·y."""
    nx, ny, nz = grid.shape
    return np.asarray(grid).transpose(2, 1, 0).reshape(nz, nx * ny)


def grid_of(layers: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """The inverse of `layers_of`: flat layer data back to an (nx, ny, nz) grid."""
    nx, ny, nz = shape
    return np.ascontiguousarray(np.asarray(layers).reshape(nz, ny, nx).transpose(2, 1, 0))
