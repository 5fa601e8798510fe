"""rbc_fem: red blood cells with shape memory in 2D/3D flows (DOLFINx / PETSc).

Units: every public function takes lengths in micrometres (µm) where its argument name ends in
``_um``; everything inside the package is SI (m, s, kg, Pa).
"""

__version__ = "0.1.0"
