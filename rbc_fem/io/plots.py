"""PNG plots of a run's diagnostics (matplotlib, non-interactive Agg backend).

:func:`plot_run` takes the diagnostics rows of a run (one dict per output time, as the simulation
records them) and writes into a folder:

* ``angles.png``: inclination angle θ, phase angle φ and, if recorded, orientation angle η of the
  cell vs t (ms), unwrapped (θ and φ have period 180°, η 360°);
* ``energy.png``: the membrane energies E_stretch, E_bend, E_area, E_total (N = J/m), on a log
  scale when all are positive, and the fluid's kinetic energy and largest speed;
* ``conservation.png``: the relative area and perimeter errors (%) with the bounds ±0.1 % (area)
  and ±0.5 % (perimeter) of the dissertation's §3.1.1;
* ``shapes.png``: up to 8 membrane snapshots side by side, each moved to its mass centre, with
  the marked particle as a dot (only when ``shapes`` is given).

A fluid-only run (rows without ``theta_deg``) gets only ``energy.png`` (kinetic energy and max
speed), and ``shapes.png`` only if shapes are passed. Columns absent from the rows, or holding only None/NaN, are skipped; a plot with nothing
to show is not written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..units import UM_PER_M

__all__ = ["plot_run", "AREA_ERROR_BOUND", "PERIMETER_ERROR_BOUND", "MAX_SNAPSHOTS"]

#: Bound on the relative area error, §3.1.1 (0.1 %).
AREA_ERROR_BOUND = 1e-3
#: Bound on the relative perimeter error, §3.1.1 (0.5 %).
PERIMETER_ERROR_BOUND = 5e-3
#: Most membrane snapshots drawn in ``shapes.png``.
MAX_SNAPSHOTS = 8

_FIGSIZE = (8.0, 6.0)
_DPI = 120
_ENERGY_TERMS = (("E_stretch", r"$E_l$ (stretch)"), ("E_bend", r"$E_b$ (bend)"),
                 ("E_area", r"$\Gamma_s$ (area)"), ("E_total", "total"))


def _column(rows: Sequence[dict], key: str) -> np.ndarray | None:
    """``key`` of every row as floats (NaN where absent, None or not a number); None when no row
    has a finite value."""
    vals = np.full(len(rows), np.nan)
    for i, row in enumerate(rows):
        v = row.get(key)
        if v is None:
            continue
        try:
            vals[i] = float(v)
        except (TypeError, ValueError):
            pass
    return vals if np.isfinite(vals).any() else None


def _unwrap(a_deg: np.ndarray, period_deg: float) -> np.ndarray:
    """Unwrap an angle history (degrees) of the given period over its finite entries; NaNs stay."""
    out = np.array(a_deg, dtype=float)
    ok = np.isfinite(out)
    k = 2.0 * np.pi / np.radians(period_deg)  # 2 for axis angles (period 180°), 1 for full ones
    out[ok] = np.degrees(np.unwrap(k * np.radians(out[ok])) / k)
    return out


def _all_positive(arrays: Iterable[np.ndarray]) -> bool:
    vals = np.concatenate([a[np.isfinite(a)] for a in arrays])
    return vals.size > 0 and bool((vals > 0).all())


def _centroid(X: np.ndarray) -> np.ndarray:
    """Area centroid of the closed polygon X (falls back to the mean of the points for a
    degenerate polygon)."""
    Xn = np.roll(X, -1, axis=0)
    c = X[:, 0] * Xn[:, 1] - X[:, 1] * Xn[:, 0]
    s = 0.5 * c.sum()
    scale = float(np.ptp(X, axis=0).prod())
    if not abs(s) > 1e-12 * scale or scale == 0.0:
        return X.mean(axis=0)
    return ((X + Xn) * c[:, None]).sum(axis=0) / (6.0 * s)


def _save(fig, path: Path, plt, **kw) -> Path:
    try:
        fig.savefig(path, dpi=_DPI, **kw)
    finally:
        plt.close(fig)
    return path


def _plot_angles(plt, t_ms, rows, name, path) -> Path | None:
    curves = []
    for key, label, period in (("theta_deg", r"$\theta$ (inclination)", 180.0),
                               ("phi_deg", r"$\varphi$ (phase)", 180.0),
                               ("eta_deg", r"$\eta$ (orientation)", 360.0)):
        a = _column(rows, key)
        if a is not None:
            curves.append((_unwrap(a, period), label))
    if not curves:
        return None
    fig, ax = plt.subplots(figsize=_FIGSIZE)
    for a, label in curves:
        ax.plot(t_ms, a, label=label)
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("angle, unwrapped (°)")
    ax.set_title(f"{name}: angles")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return _save(fig, path, plt)


def _plot_energy(plt, t_ms, rows, name, path, membrane: bool) -> Path | None:
    terms = []
    if membrane:
        terms = [(a, label) for key, label in _ENERGY_TERMS
                 if (a := _column(rows, key)) is not None]
    ke = _column(rows, "kinetic_energy")
    umax = _column(rows, "max_u")
    panels = (["membrane"] if terms else []) + (["ke"] if ke is not None else []) \
        + (["umax"] if umax is not None else [])
    if not panels:
        return None
    fig, axes = plt.subplots(len(panels), 1, sharex=True, squeeze=False,
                             figsize=(_FIGSIZE[0], 2.6 + 2.2 * len(panels)))
    axes = axes[:, 0]
    for ax, panel in zip(axes, panels):
        if panel == "membrane":
            for a, label in terms:
                ax.plot(t_ms, a, label=label)
            if _all_positive(a for a, _ in terms):
                ax.set_yscale("log")
            ax.set_ylabel("membrane energy (N)")
            ax.legend(fontsize="small")
        elif panel == "ke":
            ax.plot(t_ms, ke, color="tab:red")
            if _all_positive([ke]):
                ax.set_yscale("log")
            ax.set_ylabel("fluid kinetic energy\n(J/m in 2D)")
        else:
            ax.plot(t_ms, umax, color="tab:purple")
            ax.set_ylabel("max |u| (m/s)")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{name}: energy")
    axes[-1].set_xlabel("t (ms)")
    fig.tight_layout()
    return _save(fig, path, plt)


def _plot_conservation(plt, t_ms, rows, name, path) -> Path | None:
    panels = [(a, label, bound) for key, label, bound in
              (("area_error", "area error", AREA_ERROR_BOUND),
               ("perimeter_error", "perimeter error", PERIMETER_ERROR_BOUND))
              if (a := _column(rows, key)) is not None]
    if not panels:
        return None
    fig, axes = plt.subplots(len(panels), 1, sharex=True, squeeze=False,
                             figsize=(_FIGSIZE[0], 2.6 + 2.2 * len(panels)))
    axes = axes[:, 0]
    for ax, (a, label, bound) in zip(axes, panels):
        ax.plot(t_ms, 100.0 * a, label=label)
        for sign in (1.0, -1.0):
            ax.axhline(100.0 * sign * bound, color="k", ls="--", lw=0.8,
                       label=f"±{100.0 * bound:g} % (§3.1.1)" if sign > 0 else None)
        ax.set_ylabel(f"{label} (%)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    axes[0].set_title(f"{name}: conservation")
    axes[-1].set_xlabel("t (ms)")
    fig.tight_layout()
    return _save(fig, path, plt)


def _plot_shapes(plt, shapes, marked, name, path) -> Path | None:
    snaps = []
    for t_s, X in shapes:
        X = np.asarray(X, dtype=float)
        if X.ndim == 2 and X.shape[1] >= 2 and len(X) >= 2:
            snaps.append((float(t_s), X[:, :2]))
    if not snaps:
        return None
    n = len(snaps)
    idx = np.unique(np.rint(np.linspace(0, n - 1, min(n, MAX_SNAPSHOTS))).astype(int))
    chosen = []
    for i in idx:
        t_s, X = snaps[i]
        Y = (X - _centroid(X)) * UM_PER_M  # µm, about the mass centre
        chosen.append((t_s, Y))
    width = max(float(np.ptp(Y[:, 0])) for _, Y in chosen)
    height = max(float(np.ptp(Y[:, 1])) for _, Y in chosen)
    spacing = 1.25 * width if width > 0 else 1.0
    fig, ax = plt.subplots(figsize=(max(_FIGSIZE[0], 1.6 * len(chosen)), 3.5))
    for k, (t_s, Y) in enumerate(chosen):
        Y = Y + np.array([k * spacing, 0.0])
        ring = np.vstack([Y, Y[:1]])
        ax.plot(ring[:, 0], ring[:, 1], color="tab:blue", lw=1.2)
        if marked is not None and -len(Y) <= int(marked) < len(Y):
            ax.plot(*Y[int(marked)], "o", color="tab:red", ms=4)
        ax.text(k * spacing, Y[:, 1].max() + 0.08 * max(height, 1e-12), f"t = {t_s * 1e3:.3g} ms",
                ha="center", va="bottom", fontsize="small")
    ax.set_aspect("equal")
    ax.margins(0.05, 0.25)
    ax.set_xlabel("x − x_c + offset (µm)")
    ax.set_ylabel("y − y_c (µm)")
    ax.set_title(f"{name}: shapes")
    fig.tight_layout()
    return _save(fig, path, plt, bbox_inches="tight", pad_inches=0.2)


def plot_run(rows: Sequence[dict], out, name: str, marked: int | None = None,
             shapes: Sequence[tuple[float, np.ndarray]] | None = None) -> list[Path]:
    """Write PNG plots of a run into the folder ``out`` (created if needed); return their paths.

    ``rows``: diagnostics rows, one dict per output time, with ``step``, ``t_s`` (s),
    ``kinetic_energy`` and ``max_u`` (m/s) and, for a run with a cell, ``theta_deg``,
    ``phi_deg``, ``eta_deg``, ``xc_um``, ``yc_um``, ``area_error``, ``perimeter_error``
    (relative), ``E_stretch``, ``E_bend``, ``E_area``, ``E_total`` (N); missing columns are
    skipped. ``name`` goes in the titles. ``shapes``: optional list of (t_s, X), X an (N, 2)
    array of membrane positions in m (a closed polygon), drawn in ``shapes.png`` with the
    particle ``marked`` as a dot.

    Writes ``angles.png``, ``energy.png``, ``conservation.png`` for a cell run; only
    ``energy.png`` for a fluid-only run (no ``theta_deg``); ``shapes.png`` whenever ``shapes``
    is given. A plot with no column to show is left out.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = list(rows)
    t = _column(rows, "t_s")
    t_ms = t * 1e3 if t is not None else np.arange(len(rows), dtype=float)
    cell = _column(rows, "theta_deg") is not None

    written = []
    if cell:
        written.append(_plot_angles(plt, t_ms, rows, name, out / "angles.png"))
    if rows:
        written.append(_plot_energy(plt, t_ms, rows, name, out / "energy.png", membrane=cell))
    if cell:
        written.append(_plot_conservation(plt, t_ms, rows, name, out / "conservation.png"))
    if shapes:
        written.append(_plot_shapes(plt, shapes, marked, name, out / "shapes.png"))
    return [p for p in written if p is not None]
