"""Public validators: each checks one kind of value and names the field when it is wrong.

Every ``check_*`` takes the value and ``where`` (the field's name as the user
wrote it: ``"links[3].inertia"``, ``"grip.mass"``) and returns the value
converted (a ``float``, an array), or raises the given error class (a
:class:`~reactionless.errors.ConfigError` by default) with a message that
starts with ``where``. :func:`wrap_angle` is the one angle-wrap of the package.

Pinocchio accepts any inertia silently (a negative moment, one that breaks the
triangle inequality); :func:`check_inertia` is the gate that keeps them out.

:func:`read_toml_file` is the one reader of the package's TOML files (robots,
sidecars, configurations): whatever is wrong with the file (missing,
unreadable, not UTF-8, not TOML, nested too deeply for the parser) is one
error naming it.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError

__all__ = [
    "is_number",
    "check_number",
    "check_vector",
    "check_inertia",
    "check_rotation",
    "check_axis",
    "check_whole",
    "check_seed",
    "check_gravity",
    "GRAVITY",
    "read_toml_file",
    "wrap_angle",
]


def is_number(value: Any) -> bool:
    """True for a real number (Python or numpy), False for a bool or anything else."""
    if isinstance(value, (bool, np.bool_)):
        return False
    return isinstance(value, (int, float, np.integer, np.floating))


def check_number(value: Any, where: str, *, positive: bool = False, nonneg: bool = False,
                 error: type[Exception] = ConfigError) -> float:
    """``value`` as a finite float; ``positive``: > 0, ``nonneg``: >= 0."""
    if not is_number(value):
        raise error(f"{where}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise error(f"{where}: expected a finite number, got {value!r}")
    if positive and value <= 0.0:
        raise error(f"{where}: must be > 0, got {value!r}")
    if nonneg and value < 0.0:
        raise error(f"{where}: must be >= 0, got {value!r}")
    return value


def check_vector(value: Any, where: str, size: int, *, error: type[Exception] = ConfigError) -> np.ndarray:
    """``value`` as a finite float array of shape ``(size,)``."""
    try:
        items = list(value)
    except TypeError:
        raise error(f"{where}: expected a list of {size} numbers, got {value!r}") from None
    if len(items) != size:
        raise error(f"{where}: expected {size} numbers, got {len(items)}")
    return np.array([check_number(x, f"{where}[{k}]", error=error) for k, x in enumerate(items)])


def check_inertia(value: Any, where: str, *, error: type[Exception] = ConfigError) -> np.ndarray:
    """A rotational inertia about the centre of mass, as a (3, 3) array.

    A scalar ``I`` means ``I * eye(3)``. The matrix must be symmetric (to
    1e-9 relative), positive definite, and its principal moments must satisfy
    the triangle inequality ``I1 + I2 >= I3`` (to 1e-9 relative), which every
    real body does.
    """
    if is_number(value):
        return check_number(value, where, positive=True, error=error) * np.eye(3)
    try:
        rows = [list(row) for row in value]
    except TypeError:
        raise error(f"{where}: expected a number or a 3x3 matrix, got {value!r}") from None
    if len(rows) != 3 or any(len(row) != 3 for row in rows):
        raise error(f"{where}: expected a number or a 3x3 matrix")
    I = np.array([[check_number(x, f"{where}[{i}][{j}]", error=error) for j, x in enumerate(row)]
                  for i, row in enumerate(rows)])
    scale = float(np.max(np.abs(I)))
    with np.errstate(over="ignore", invalid="ignore"):  # entries near the largest float: refused below
        sym = 0.5 * (I + I.T)
        if not np.all(np.isfinite(sym)):
            raise error(f"{where}: the inertia matrix is too large to compute with (entries up to {scale:.6g})")
        if scale == 0.0 or not np.allclose(I, I.T, rtol=0.0, atol=1e-9 * scale):
            raise error(f"{where}: the inertia matrix must be symmetric and non-zero")
        moments = np.linalg.eigvalsh(sym)
        if moments[0] <= 0.0:
            raise error(f"{where}: the inertia matrix must be positive definite "
                        f"(principal moments {', '.join(f'{m:.6g}' for m in moments)})")
        if moments[0] + moments[1] < moments[2] * (1.0 - 1e-9):
            raise error(f"{where}: the principal moments {', '.join(f'{m:.6g}' for m in moments)} "
                        "break the triangle inequality (I1 + I2 >= I3): no rigid body has them")
    return sym


def check_rotation(value: Any, where: str, *, error: type[Exception] = ConfigError) -> np.ndarray:
    """A (3, 3) rotation matrix (orthonormal to 1e-9, determinant +1)."""
    R = np.asarray(value, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise error(f"{where}: expected a finite 3x3 rotation matrix")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0.0:
        raise error(f"{where}: not a rotation matrix (R^T R != I or det R < 0)")
    return R


def check_axis(value: Any, where: str, *, error: type[Exception] = ConfigError) -> np.ndarray:
    """A joint axis: three numbers, non-zero, returned normalised."""
    a = check_vector(value, where, 3, error=error)
    norm = float(np.linalg.norm(a))
    if norm < 1e-12:
        raise error(f"{where}: the axis must be non-zero")
    return a / norm


def check_whole(value: Any, where: str, *, minimum: int = 0, error: type[Exception] = ConfigError) -> int:
    """``value`` as an ``int``: a whole number (not a bool, not a float) >= ``minimum``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise error(f"{where}: expected a whole number, got {value!r}")
    if value < minimum:
        raise error(f"{where}: must be a whole number >= {minimum}, got {value!r}")
    return int(value)


def check_seed(value: Any, where: str = "seed", *, error: type[Exception] = ConfigError) -> int:
    """A random seed: a whole number >= 0 (numpy's ``SeedSequence`` takes no negative one)."""
    return check_whole(value, where, minimum=0, error=error)


#: Named gravity vectors [m/s^2], world frame, z up (a planar robot's plane is x-y: these act across it, carried
#: by the plane, as on the paper's air table; give [0, -9.81, 0] for a planar robot in a vertical plane).
#: ``asteroid``: 1e-4 m/s^2, the order of a small asteroid's surface gravity (issue 10's example; inferred: the
#: paper has no gravity).
GRAVITY: dict[str, tuple[float, float, float]] = {
    "zero": (0.0, 0.0, 0.0),
    "asteroid": (0.0, 0.0, -1.0e-4),
    "lab": (0.0, 0.0, -9.81),
}


#: The largest gravity accepted [m/s^2]: past it the forces of a 1 kg robot stop being numbers worth printing
#: (1e308 overflows to inf and NaN); about 100 times the lab's, far beyond any planet's surface.
GRAVITY_MAX = 1.0e3


def check_gravity(value: Any, where: str = "gravity", *, error: type[Exception] = ConfigError) -> tuple[float, ...]:
    """A gravity vector (gx, gy, gz) [m/s^2] from a name of :data:`GRAVITY`, three finite numbers, or a string
    of three numbers separated by commas or spaces."""
    if isinstance(value, str):
        text = value.strip()
        if text in GRAVITY:
            return GRAVITY[text]
        parts: list = [p for p in text.replace(",", " ").split() if p]
    elif isinstance(value, (list, tuple, np.ndarray)):
        parts = list(np.ravel(np.asarray(value, dtype=object)))
    else:
        parts = []
    try:
        g = tuple(float(p) for p in parts if not isinstance(p, bool))
    except (TypeError, ValueError):
        g = ()
    if len(g) != 3 or len(parts) != 3 or not all(math.isfinite(x) for x in g):
        raise error(f"{where}: expected one of {', '.join(GRAVITY)} or three finite numbers gx, gy, gz "
                    f"[m/s^2], got {value!r}")
    if math.hypot(*g) > GRAVITY_MAX:
        raise error(f"{where}: at most {GRAVITY_MAX:g} m/s^2 (about 100 times the lab's), got {math.hypot(*g):.4g}")
    return tuple(x + 0.0 for x in g)  # -0.0 -> 0.0


def read_toml_file(path: str | Path, *, what: str = "configuration file",
                   error: type[Exception] = ConfigError) -> dict:
    """The parsed TOML file ``path``; any problem reading it raises ``error`` naming the file and ``what`` it is."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a {what}: not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise error(f"{path}: not a {what}: arrays or tables nested too deeply to read") from None


def wrap_angle(angle):
    """Angle(s) wrapped to ``[-pi, pi)``; a float for a float, an array for an array."""
    wrapped = (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped
