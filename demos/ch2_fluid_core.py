# # Chapter 2: the fluid solver (§2.3.1–§2.3.4)
#
# This demo walks through the fluid core of rbc_fem on the flows the dissertation's scenes are
# built on, and checks each against its exact solution.
#
# The Navier–Stokes equations (2.1)–(2.2),
#
# $$\rho(\partial_t \mathbf u + \mathbf u\cdot\nabla\mathbf u) = -\nabla p + \mu\Delta\mathbf u + \mathbf f,
#   \qquad \nabla\cdot\mathbf u = 0,$$
#
# are discretised with P1-iso-P2 velocity and P1 pressure (§2.3.2) and advanced by the Lie
# scheme (2.37)–(2.40): an $L^2$ projection onto divergence-free fields, a wave-like advection
# step, and a backward-Euler diffusion step that carries the body force.
#
# Run it with `python demos/ch2_fluid_core.py [output-folder]` (or under `mpiexec -n 2`); it writes its
# errors to `results.md` and `numbers.json` there (default `output/ch2_fluid_core`).

# +
import sys
from pathlib import Path

import numpy as np

from rbc_fem._dolfinx import MPI
from rbc_fem.domain import rectangle
from rbc_fem.fluid import BodyForce, FlowConditions, FluidSystem, GoAndStop, LieSplitting, Wall
from rbc_fem.fluid.exact import couette, poiseuille_startup
from rbc_fem.fluid.spaces import owned_dof_coordinates
from rbc_fem.params import FluidParameters
from rbc_fem.runs import write_results

comm = MPI.COMM_WORLD
out = Path(sys.argv[1] if len(sys.argv) > 1 else "output/ch2_fluid_core")
fluid = FluidParameters()  # ρ = 1 g/cm³, μ = 0.012 g/(cm·s), in SI
W = 10e-6  # the narrow channel of §3.5: 10 µm
t_visc = W**2 / fluid.nu
results = []


def max_rel_error(system, u, exact, scale):
    """max |u_x - exact(y)| / scale over all nodes (all ranks)."""
    x = owned_dof_coordinates(system.V)
    ux = system.to_function(u).x.array[: system.d * x.shape[0]].reshape(-1, system.d)[:, 0]
    return comm.allreduce(float(np.abs(ux - exact(x[:, 1])).max(initial=0.0)), op=MPI.MAX) / scale
# -

# ## 1. Start-up of plane Poiseuille flow
#
# The §3.5 channel is periodic in x with walls at y = 0 and y = W. The flow is driven by a body
# force G (the pressure gradient), chosen for a centre-line speed of 2.5 cm/s, and starts from rest.
# Its exact solution is a Fourier sine series (`rbc_fem.fluid.exact.poiseuille_startup`).

# +
u_max = 0.025
G = 8 * fluid.mu * u_max / W**2
domain = rectangle(20, 10, 0.25)
flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin", "ymax"))], body_forces=[BodyForce((G, 0.0))])
system = FluidSystem(domain, fluid, flow)
solver = LieSplitting(system, dt=1e-3 * t_visc)
for t_check in (0.02 * t_visc, 0.1 * t_visc, 0.5 * t_visc):
    while solver.t < t_check - 1e-12:
        solver.step()
    err = max_rel_error(system, solver.u,
                        lambda y: poiseuille_startup(y, solver.t, 0, W, G, fluid.mu, fluid.rho), u_max)
    results.append(("start-up Poiseuille", f"t = {solver.t / t_visc:.2f} W²/ν", err))
# -

# ## 2. Go-and-stop: Couette flow whose walls stop
#
# The go-and-stop scenes (§3.1.2, §4.2.3) stop the walls suddenly. A `GoAndStop(t_stop)` schedule
# multiplies the wall speed; the boundary data are assembled once and only rescaled. From the
# steady Couette profile, the flow after the stop decays in even sine modes.

# +
U = 5e-3
stop = GoAndStop(t_stop=0.0)
flow = FlowConditions(periodic=(0,), walls=[Wall(("ymin",), (-U, 0.0), stop), Wall(("ymax",), (U, 0.0), stop)])
system = FluidSystem(rectangle(2, 10, 0.125), fluid, flow)
solver = LieSplitting(system, dt=1e-4 * t_visc)
solver.set_velocity(lambda x: np.vstack([couette(x[1], 0, W, -U, U), 0 * x[0]]))
while solver.t < 0.02 * t_visc - 1e-12:
    solver.step()
n = np.arange(2, 400, 2)[:, None]


def decayed(y):
    return (-4 * U / (n * np.pi) * np.sin(n * np.pi * y[None, :] / W)
            * np.exp(-(n**2) * np.pi**2 * solver.t / t_visc)).sum(axis=0)


results.append(("go-and-stop Couette", "t = 0.02 W²/ν after stop", max_rel_error(system, solver.u, decayed, U)))
# -

# ## Verification
#
# Every error is relative to the flow's speed scale; the bounds are what this resolution gives.

# +
text = "\n".join([f"{'flow':22s} {'when':28s} max error",
                  *(f"{name:22s} {when:28s} {err:.2e}" for name, when, err in results)])
write_results("ch2_fluid_core", text, out, record=False,
              numbers={f"{name}, {when}": {"max_error": err} for name, when, err in results})
assert all(err < 5e-3 for _, _, err in results), results
# -
