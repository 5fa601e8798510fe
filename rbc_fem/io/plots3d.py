"""The plots of a 3D cell's run (matplotlib, Agg): shape and conservation histories.

``shape3d.png``: D_A and D_T (§4.2.1), the extents L ≥ W ≥ B along the principal axes, the
Taylor deformation, and the angles θ (inclination in the shear plane) and φ (the marked particle's
phase), unwrapped; ``conservation3d.png``: the volume, global-area and largest local-area changes
against §4.2.2's level-2 bounds (±0.4 %, ±0.7 %, 1 %). Columns as written by
:meth:`rbc_fem.cells.network3d.Network3DCell.record`; missing columns are skipped.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["plot_cell3d", "BOUNDS_3D"]

#: §4.2.2, level 2 at Ca = 2.8: volume, global area, local area (relative)
BOUNDS_3D = {"volume_error": 4e-3, "area_error": 7e-3, "max_local_area_error": 1e-2}


def _col(rows, key) -> np.ndarray | None:
    v = np.array([float(r.get(key, np.nan)) for r in rows])
    return v if np.isfinite(v).any() else None


def plot_cell3d(rows: Sequence[dict], out, name: str) -> list[Path]:
    """Write ``shape3d.png`` and ``conservation3d.png`` into ``out``; return the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = list(rows)
    t = _col(rows, "t_s")
    if t is None or len(rows) < 2:
        return []
    t_ms = 1e3 * t
    written = []

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8.0, 9.0))
    for key, label in (("D_A_um", "$D_A$"), ("D_T_um", "$D_T$"), ("L_um", "L"), ("W_um", "W"), ("B_um", "B")):
        if (a := _col(rows, key)) is not None:
            axes[0].plot(t_ms, a, label=label, ls="-" if key.startswith("D_") else ":")
    axes[0].set_ylabel("length (µm)")
    axes[0].legend(fontsize="small", ncol=5)
    if (a := _col(rows, "taylor_deformation")) is not None:
        axes[1].plot(t_ms, a, color="tab:green")
    axes[1].set_ylabel("Taylor (L − B)/(L + B)")
    for key, label in (("theta_deg", r"$\theta$ (inclination)"), ("phi_deg", r"$\varphi$ (phase)")):
        if (a := _col(rows, key)) is not None:
            axes[2].plot(t_ms, np.degrees(np.unwrap(np.radians(a), period=np.pi)), label=label)
    axes[2].set_ylabel("angle, unwrapped (°)")
    axes[2].legend(fontsize="small")
    axes[2].set_xlabel("t (ms)")
    axes[0].set_title(f"{name}: 3D cell shape")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "shape3d.png", dpi=120)
    plt.close(fig)
    written.append(out / "shape3d.png")

    panels = [(key, a) for key in BOUNDS_3D if (a := _col(rows, key)) is not None]
    if panels:
        fig, axes = plt.subplots(len(panels), 1, sharex=True, squeeze=False, figsize=(8.0, 2.6 + 2.2 * len(panels)))
        for ax, (key, a) in zip(axes[:, 0], panels):
            b = BOUNDS_3D[key]
            ax.plot(t_ms, 100.0 * a)
            for sign in ((1.0,) if key == "max_local_area_error" else (1.0, -1.0)):
                ax.axhline(100.0 * sign * b, color="k", ls="--", lw=0.8)
            ax.set_ylabel(f"{key.replace('_', ' ')} (%)")
            ax.grid(True, alpha=0.3)
        axes[0, 0].set_title(f"{name}: conservation (dashed: §4.2.2 level-2 bounds)")
        axes[-1, 0].set_xlabel("t (ms)")
        fig.tight_layout()
        fig.savefig(out / "conservation3d.png", dpi=120)
        plt.close(fig)
        written.append(out / "conservation3d.png")
    return written
