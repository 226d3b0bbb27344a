"""Type stub of the plant's compiled RK4 substep (``_rk4.c``; its header is the spec)."""

from offboard.core.model import FloatArray

def substep(
    x0: FloatArray,
    w0: FloatArray,
    command: FloatArray,
    lag: FloatArray | None,
    tau: FloatArray,
    params: FloatArray,
    dt: float,
    accel: FloatArray | None,
    alpha: FloatArray | None,
    x_out: FloatArray,
    w_out: FloatArray,
    /,
) -> None:
    """One RK4 substep of every flight: ``(12, B)`` states and ``(4, B)`` rotor speeds (rad/s)
    into ``x_out`` and ``w_out``; ``dt`` in s."""

def substeps(
    x0: FloatArray,
    w0: FloatArray,
    targets: FloatArray,
    lag: FloatArray | None,
    tau: FloatArray,
    params: FloatArray,
    dt: float,
    x_out: FloatArray,
    w_out: FloatArray,
    /,
) -> None:
    """S undisturbed substeps of every flight, substep k commanded ``targets[k]``
    (``(S, 4, B)``, rad/s), as S calls of :func:`substep` would make them; ``dt`` in s."""
