# # Chapter 3 (quick): a red blood cell in shear flow, explicit immersed boundary
#
# The 2D cell of §2.1 — 76 particles joined by springs, with stretching (2.6), bending with shape
# memory (2.7) and an area penalty (2.8) — is suspended in shear flow (2.3)-(2.4) and coupled to
# the fluid by the immersed boundary method (2.66)-(2.73): its forces are spread onto the
# lattice with Peskin's delta, it moves with the interpolated fluid velocity.
#
# Quick profile: a 24 × 12 µm channel at h = 1/8 µm (the dissertation's mesh size), the
# dissertation's membrane parameters, α = 0.5, γ̇ = 1e5 s⁻¹ (Ca = 91, tank-treading, §3.2), 5
# strain units. Outputs: fluid XDMF (velocity, pressure) and the membrane as its own moving mesh
# (`membrane.xdmf`), both for ParaView.
#
# `python demos/ch3_cell_in_shear_quick.py [--smoke] [output-folder]` (`--smoke`: the first 200 of
# its 5000 steps, same code path, verification of the outcome skipped; the test suite runs it).

# +
import argparse
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.analysis.angles import inclination_angle  # θ of §3.2, the long axis against the flow
from rbc_fem.domain import rectangle
from rbc_fem.fluid import FlowConditions, FluidSystem, LieSplitting, Wall
from rbc_fem.ib.explicit import ExplicitIB
from rbc_fem.io.membrane_xdmf import MembraneWriter
from rbc_fem.io.xdmf import FluidWriter
from rbc_fem.membrane import Ring2DParameters, get_rest_shape
from rbc_fem.params import FluidParameters
from rbc_fem.runs import write_results

ap = argparse.ArgumentParser(description="a cell in shear flow, explicit immersed boundary (quick)")
ap.add_argument("out", nargs="?", default="output/ch3_cell_in_shear_quick", help="output folder")
ap.add_argument("--smoke", action="store_true", help="the first 200 steps only (no outcome asserted)")
args = ap.parse_args()
comm = MPI.COMM_WORLD
out = Path(args.out)
# -

# ## The flow: walls at ±γ̇H/2, periodic in x

# +
gamma_dot = 1e5  # 1/s
H = 12e-6
domain = rectangle(24, 12, 1 / 8, origin_um=(-12, -6))
u_wall = gamma_dot * H / 2
flow = FlowConditions(periodic=(0,), walls=[Wall(("ymax",), (u_wall, 0.0)), Wall(("ymin",), (-u_wall, 0.0))])
system = FluidSystem(domain, FluidParameters(), flow)
dt = 1e-8  # s: below the explicit limit (2.1e-8 s measured at h = 1/8 µm with k_l = 5e-8 N, benchmarks/stable_dt.py)
fluid = LieSplitting(system, dt, advection=True)
fluid.set_velocity(lambda x: np.vstack([gamma_dot * x[1], 0 * x[0]]))
# -

# ## The cell: the biconcave rest shape (s* = 0.481) is also its natural state (α = 0.5)
#
# Tilted by 45° so that the shear deforms it at once.

# +
rest = get_rest_shape(Ring2DParameters(alpha=0.5), swelling_ratio=0.481)
membrane = rest.model()
c, s_ = np.cos(np.pi / 4), np.sin(np.pi / 4)
X0 = rest.X @ np.array([[c, s_], [-s_, c]])
cell = ExplicitIB(fluid, membrane, X0, midpoint=True)
# -

# ## Time loop with output every 500 steps (and at the last)

# +
n_steps = 200 if args.smoke else int(round(5.0 / gamma_dot / dt))
fw = FluidWriter(system, out)
mw = MembraneWriter(out / "membrane.xdmf", MembraneWriter.ring_cells(76), comm)
history = []
for n in range(n_steps + 1):
    if n % 500 == 0 or n == n_steps:
        fw.write(cell.t, fluid.u, fluid.p)
        mw.write(cell.t, cell.X, force=cell.F, velocity=cell.U)
        history.append((cell.t * gamma_dot, np.degrees(inclination_angle(cell.X)), membrane.area(cell.X) / membrane.area(X0) - 1,
                        membrane.perimeter(cell.X) / membrane.perimeter(X0) - 1))
    if n < n_steps:
        cell.step()
fw.close()
# -

# ## Verification
#
# The cell stays intact and conserves its area and perimeter within §3.1.1's bounds (0.1 %,
# 0.5 %), and the shear turns its long axis toward the flow (the inclination falls from 45°).

# +
area_err = max(abs(h[2]) for h in history)
perim_err = max(abs(h[3]) for h in history)
text = "\n".join([f"{'strain':>7s} {'θ (deg)':>8s} {'area err':>10s} {'perim err':>10s}",
                  *(f"{g:7.2f} {th:8.2f} {da:10.2e} {dp:10.2e}" for g, th, da, dp in history),
                  f"outputs in {out}/"])
write_results("ch3_cell_in_shear_quick", text, out, record=False,
              numbers={"cell": {"final_theta_deg": float(history[-1][1]), "max_area_error": float(area_err),
                                "max_perimeter_error": float(perim_err), "steps": n_steps}})
assert np.all(np.isfinite(cell.X))
assert area_err < 1e-3 and perim_err < 5e-3, (area_err, perim_err)
if not args.smoke:
    assert history[-1][1] < 40.0, history[-1]
# -
