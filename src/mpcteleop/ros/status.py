"""The assistance's status as ``/mpc/status`` shows it, in the bag and in the live view.

One source for both: the bag's ``diagnostic_msgs/DiagnosticArray`` and the live view's JSON
carry the same name, level, message and values.
"""

from __future__ import annotations

from ..avoidance.base import STATUS_NAMES, Status

__all__ = ["STATUS_NAME", "status_level", "status_message", "status_values"]

STATUS_NAME = "mpc"  # the DiagnosticStatus name

# diagnostic_msgs levels: 0 OK, 1 WARN, 2 ERROR, 3 STALE. WARN: the fallback acted (slack,
# late, failed); anything else (an error) is ERROR.
_LEVEL: dict[int, int] = {
    Status.OK: 0,
    Status.INACTIVE: 0,
    Status.SOFT: 1,
    Status.LATE: 1,
    Status.FAILED: 1,
}


def status_level(status: int) -> int:
    """The diagnostic level of an assistance status (0 OK, 1 WARN, 2 ERROR)."""
    return _LEVEL.get(int(status), 2)


def status_message(status: int) -> str:
    """The status's name (``ok``, ``soft``...), as the DiagnosticStatus message."""
    return STATUS_NAMES.get(int(status), f"status {int(status)}")


def status_values(
    status: int, solve_ms: float, active: int, limited: int | None = None
) -> dict[str, str]:
    """The DiagnosticStatus key-value pairs: the status code, the solve's wall time [ms],
    the obstacle constraints after culling and, when given, the ticks since the previous
    solve in which the collision monitor limited the speed."""
    values = {
        "status": str(int(status)),
        "solve_ms": f"{solve_ms:.6g}",
        "active_constraints": str(int(active)),
    }
    if limited is not None:
        values["monitor_limited_ticks"] = str(int(limited))
    return values
