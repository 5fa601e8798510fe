"""Off-screen pictures and movies of triangulated membranes (the 3D cell of Chapter 4) with pyvista.

:func:`render_membranes` draws one or several shapes (X, triangles) side by side or in a grid, each
panel with its camera view, title and an optional marked node (a sphere glyph, the dissertation's
marked particle); :func:`write_membrane_movie` writes a GIF (or, with imageio-ffmpeg, an MP4) of a
sequence of frames with a fixed camera; :class:`MembraneSnapshots` writes a run's pictures, one
PNG per chosen record, each written atomically (a killed run leaves only whole pictures). Everything renders off screen (``pyvista.OFF_SCREEN``), so
no X server is needed (VTK may print a harmless "bad X server connection" warning). pyvista is the
``viz`` extra and is imported only when a picture is made. Coordinates are drawn in µm.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..units import UM_PER_M

__all__ = ["VIEWS", "render_membranes", "write_membrane_movie", "MembraneSnapshots"]

#: The camera views a panel may ask for: looking down -z ("xy"), along +y ("xz"), down -x ("yz"),
#: or isometric ("iso").
VIEWS = ("xy", "xz", "yz", "iso")
_UM = UM_PER_M   # metres -> µm for drawing (VTK's default clipping and picking assume O(1) scenes)


def _pyvista():
    try:
        import pyvista
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("rbc_fem.io.render3d needs pyvista (the 'viz' extra): "
                          "pip install 'rbc_fem[viz]' or pip install pyvista") from exc
    pyvista.OFF_SCREEN = True
    return pyvista


def _polydata(pv, X: np.ndarray, triangles: np.ndarray, what: str):
    X = np.asarray(X, dtype=float)
    T = np.asarray(triangles)
    if X.ndim != 2 or X.shape[1] != 3 or not np.all(np.isfinite(X)):
        raise ValueError(f"{what}: X of shape {X.shape}: accepted finite (n, 3) positions in m")
    if (T.ndim != 2 or T.shape[1] != 3 or T.size == 0 or not np.issubdtype(T.dtype, np.integer)
            or T.min() < 0 or T.max() >= X.shape[0]):
        raise ValueError(f"{what}: triangles of shape {T.shape}, dtype {T.dtype}: accepted (m, 3) "
                         f"integer node indices in 0..{X.shape[0] - 1}")
    faces = np.column_stack([np.full(T.shape[0], 3), T]).astype(np.int64).ravel()
    return pv.PolyData(X * _UM, faces)


def _per_panel(value, n: int, name: str, default=None) -> list:
    """One value per panel: a scalar (or None) repeated, or a sequence of length n."""
    if value is None or isinstance(value, (str, int, np.integer)):
        return [default if value is None else value] * n
    out = list(value)
    if len(out) != n:
        raise ValueError(f"{name} = {value!r}: accepted one value or a sequence of {n} (one per panel)")
    return out


def _set_view(plotter, view: str, bounds=None, zoom: float = 1.3) -> None:
    if view not in VIEWS:
        raise ValueError(f"view = {view!r}: accepted {', '.join(map(repr, VIEWS))}")
    {"xy": plotter.view_xy, "xz": plotter.view_xz, "yz": plotter.view_yz,
     "iso": plotter.view_isometric}[view]()
    if bounds is not None:
        plotter.reset_camera(bounds=bounds)
    plotter.camera.zoom(zoom)


def _add_membrane(pv, plotter, mesh, marked, color: str, show_edges: bool, marker_radius):
    plotter.add_mesh(mesh, color=color, show_edges=show_edges, edge_color="#333333",
                     smooth_shading=not show_edges)
    glyph = None
    if marked is not None:
        marked = int(marked)
        if not 0 <= marked < mesh.n_points:
            raise ValueError(f"marked = {marked}: accepted a node index in 0..{mesh.n_points - 1}")
        b = np.asarray(mesh.bounds, dtype=float)
        r = marker_radius * _UM if marker_radius else 0.04 * float(np.max(b[1::2] - b[0::2]))
        glyph = pv.Sphere(radius=r, center=mesh.points[marked])
        plotter.add_mesh(glyph, color="red")
    return glyph


def render_membranes(shapes, path: str | Path, *, marked=None, views="iso", titles=None,
                     grid: tuple[int, int] | None = None, panel_size: tuple[int, int] = (400, 400),
                     color: str = "#e8a09a", show_edges: bool = True,
                     marker_radius: float | None = None, background: str = "white", zoom: float = 1.3) -> Path:
    """Render triangulated membranes to a PNG, one panel each.

    Args:
        shapes: one ``(X, triangles)`` pair or a sequence of them; X (n, 3) in m, triangles (m, 3).
        path: the PNG to write (its folder is created).
        marked: a node index shown as a red sphere glyph, the same for every panel, or one per
            panel (None: no marker).
        views: one of :data:`VIEWS` for every panel, or one per panel.
        titles: one title per panel (or None).
        grid: (rows, cols) of panels; default one row, side by side.
        panel_size: pixels (width, height) of one panel.
        marker_radius: the glyph's radius in m (default 4 % of the shape's largest extent).
        zoom: the camera's zoom on the shape's bounds (1: the whole bounding sphere in view).

    Returns the path written.
    """
    pv = _pyvista()
    if isinstance(shapes, tuple) and len(shapes) == 2 and isinstance(shapes[0], np.ndarray):
        shapes = [shapes]
    shapes = list(shapes)
    n = len(shapes)
    if n == 0:
        raise ValueError("render_membranes: shapes is empty: accepted one (X, triangles) pair or a "
                         "sequence of them")
    rows, cols = (1, n) if grid is None else grid
    if not (isinstance(rows, int) and isinstance(cols, int) and rows >= 1 and cols >= 1
            and rows * cols >= n):
        raise ValueError(f"grid = {grid!r}: accepted (rows, cols) of positive integers with "
                         f"rows * cols >= {n} (the number of shapes)")
    marks = _per_panel(marked, n, "marked")
    view_list = _per_panel(views, n, "views")
    title_list = _per_panel(titles, n, "titles", default="")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plotter = pv.Plotter(off_screen=True, shape=(rows, cols),
                         window_size=(cols * panel_size[0], rows * panel_size[1]))
    try:
        plotter.set_background(background)
        for i, (shape, mk, view, title) in enumerate(zip(shapes, marks, view_list, title_list)):
            plotter.subplot(i // cols, i % cols)
            mesh = _polydata(pv, *shape, what=f"render_membranes: shape {i}")
            _add_membrane(pv, plotter, mesh, mk, color, show_edges, marker_radius)
            if title:
                plotter.add_text(str(title), font_size=10, color="black")
            _set_view(plotter, view, zoom=zoom)
        plotter.screenshot(str(path))
    finally:
        plotter.close()
    return path


def write_membrane_movie(frames, triangles: np.ndarray, path: str | Path, *, marked: int | None = None,
                         view: str = "iso", fps: float = 10.0, titles: Sequence[str] | None = None,
                         window_size: tuple[int, int] = (480, 480), color: str = "#e8a09a",
                         show_edges: bool = True, background: str = "white") -> Path:
    """Write a movie of a moving membrane: ``frames`` (T, n, 3) positions in m (or a sequence of
    (n, 3) arrays) on the fixed ``triangles``, one picture per frame with the camera fixed on the
    bounds of all frames. ``.gif`` is written by pyvista's ``open_gif``; ``.mp4`` (or another movie
    suffix) by ``open_movie``, which needs imageio-ffmpeg. ``titles``: one text per frame (e.g. the
    time). Returns the path written."""
    pv = _pyvista()
    F = np.asarray(frames, dtype=float)
    if F.ndim != 3 or F.shape[0] == 0 or F.shape[2] != 3:
        raise ValueError(f"write_membrane_movie: frames of shape {F.shape}: accepted (T, n, 3) "
                         "positions in m with T >= 1")
    text = _per_panel(titles, F.shape[0], "titles", default="")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh = _polydata(pv, F[0], triangles, what="write_membrane_movie")
    lo, hi = F.min(axis=(0, 1)) * _UM, F.max(axis=(0, 1)) * _UM
    bounds = [lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]]
    plotter = pv.Plotter(off_screen=True, window_size=window_size)
    try:
        plotter.set_background(background)
        glyph = _add_membrane(pv, plotter, mesh, marked, color, show_edges, None)
        g0 = None if glyph is None else np.array(glyph.points)
        label = plotter.add_text(text[0], font_size=10, color="black")
        _set_view(plotter, view, bounds, zoom=1.0)   # every frame inside the picture
        if path.suffix.lower() == ".gif":
            try:
                import imageio  # noqa: F401  (pyvista's open_gif writes through it)
            except ImportError as exc:
                raise ImportError("write_membrane_movie: a .gif needs imageio (in the 'viz' extra): "
                                  "pip install imageio") from exc
            plotter.open_gif(str(path), fps=fps)
        else:
            try:
                plotter.open_movie(str(path), framerate=fps)
            except Exception as exc:
                raise ImportError(f"write_membrane_movie: {path.suffix} needs imageio-ffmpeg "
                                  f"(pip install imageio-ffmpeg), or write a .gif ({exc})") from exc
        for k in range(F.shape[0]):
            mesh.points = F[k] * _UM
            if glyph is not None:
                glyph.points = g0 + (F[k, marked] - F[0, marked]) * _UM
            label.SetText(2, text[k])   # the upper-left corner, where add_text put it
            plotter.write_frame()
    finally:
        plotter.close()
    return path


class MembraneSnapshots:
    """A run's membrane pictures: :meth:`write` renders the shape at one record into
    ``folder/membrane_<step>.png`` (panels ``views``, the marked particle as a red sphere, the time
    in the titles). Each picture is rendered to a temporary name and renamed when complete, so a
    run killed while rendering never leaves a broken or half-written picture and never touches
    the pictures already written. Written by the caller's rank 0 only (``rank``)."""

    def __init__(self, folder: str | Path, triangles: np.ndarray, marked: int | None = None,
                 views: Sequence[str] = ("xy", "iso"), rank: int = 0):
        for v in views:
            if v not in VIEWS:
                raise ValueError(f"MembraneSnapshots: view {v!r}: accepted {', '.join(map(repr, VIEWS))}")
        self.folder, self.triangles, self.marked = Path(folder), np.asarray(triangles), marked
        self.views, self.rank = tuple(views), rank
        self.written: list[Path] = []

    def write(self, t: float, step: int, X: np.ndarray) -> Path | None:
        """The picture of positions ``X`` (n, 3) in m at time ``t`` (s), record step ``step``."""
        if self.rank != 0:
            return None
        path = self.folder / f"membrane_{int(step):08d}.png"
        tmp = path.with_name(f".{path.stem}.partial.png")
        titles = [f"t = {t * 1e3:.4g} ms ({v})" for v in self.views]
        render_membranes([(X, self.triangles)] * len(self.views), tmp, marked=self.marked, views=list(self.views),
                         titles=titles, zoom=1.0)  # an elongated cell stays whole in the picture
        tmp.replace(path)
        self.written.append(path)
        return path
