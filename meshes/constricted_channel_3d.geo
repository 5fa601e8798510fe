// Body-fitted 3D constricted channel of the dissertation §4.5, in micrometres, for rbc_fem:
// the box (-5,5) x (-5,5) x (0,50) minus the blockage, i.e. the points with
//   Y1(z) < y < Y2(z) = -Y1(z),
//   Y1(z) = -(5/2) (1 + exp((5/2)(1 - z/10)))  for 10 <= z <= 40,  -5 elsewhere    (eq. (4.4)),
// with an abrupt step (y = -2.5014 back to -5) at z = 40. The (y, z) cross-section is built at
// x = -5 and extruded along x to x = 5.
//
// This mesh is the coarse mesh T_2h (element size 2h): load the saved .msh with
//   rbc_fem.domain.from_msh("constricted_channel_3d.msh", unit="um")
// which refines it once to T_h (§2.3.2). rbc_fem.domain.constricted_channel_3d(h) builds the same.
// Boundaries: "zmin" (z = 0), "zmax" (z = 50), "wall" (the y-walls, the step faces, x = +-5).

SetFactory("OpenCASCADE");
DefineConstant[
  h = {1, Min 0.1, Max 2.5, Name "Parameters/1 h: FINE mesh size (um); gmsh meshes at 2h"},
  periodic_z = {1, Choices{0, 1}, Name "Parameters/2 periodic in z (z = 0 and z = 50 match)"}
];

L = 50;      // channel length (z)
w = 5;       // half width in y outside the constriction
depth = 10;  // extent in x: (-depth/2, depth/2)
s0 = 10;     // start of the constriction
s1 = 40;     // end of the constriction (step)
x0 = -depth / 2;

// the curved walls: interpolating splines through points every min(h, 0.25) um
ds = Min(h, 0.25);
n = Ceil((s1 - s0) / ds) + 1;
For i In {0 : n - 1}
  s = s0 + (s1 - s0) * i / (n - 1);
  lo[i] = newp; Point(lo[i]) = {x0, -2.5 * (1 + Exp(2.5 * (1 - s / 10))), s};
EndFor
For i In {0 : n - 1}
  s = s1 - (s1 - s0) * i / (n - 1);
  up[i] = newp; Point(up[i]) = {x0, 2.5 * (1 + Exp(2.5 * (1 - s / 10))), s};
EndFor

pa = newp; Point(pa) = {x0, -w, 0};
pb = newp; Point(pb) = {x0, -w, L};
pc = newp; Point(pc) = {x0, w, L};
pd = newp; Point(pd) = {x0, w, 0};
sl = newp; Point(sl) = {x0, -w, s1};
sh = newp; Point(sh) = {x0, w, s1};

inlet = newl; Line(inlet) = {pa, pd};
outlet = newl; Line(outlet) = {pb, pc};
w1 = newl; Line(w1) = {pa, lo[0]};
w2 = newl; Spline(w2) = {lo[]};
w3 = newl; Line(w3) = {lo[n - 1], sl};
w4 = newl; Line(w4) = {sl, pb};
w5 = newl; Line(w5) = {pc, sh};
w6 = newl; Line(w6) = {sh, up[0]};
w7 = newl; Spline(w7) = {up[]};
w8 = newl; Line(w8) = {up[n - 1], pd};

Curve Loop(1) = {w1, w2, w3, w4, outlet, w5, w6, w7, w8, inlet};
Plane Surface(1) = {1};
Extrude {depth, 0, 0} { Surface{1}; }

eps = 1e-6;
zmin() = Surface In BoundingBox {-w - 1, -w - 1, -eps, w + 1, w + 1, eps};
zmax() = Surface In BoundingBox {-w - 1, -w - 1, L - eps, w + 1, w + 1, L + eps};
wall() = Surface{:};
wall() -= {zmin(), zmax()};

If (periodic_z)
  Periodic Surface {zmax()} = {zmin()} Translate {0, 0, L};
EndIf

Physical Volume("fluid", 100) = Volume{:};
Physical Surface("zmin", 1) = {zmin()};
Physical Surface("zmax", 2) = {zmax()};
Physical Surface("wall", 3) = {wall()};

// T_2h: uniform element size 2h
Mesh.MeshSizeMin = 2 * h;
Mesh.MeshSizeMax = 2 * h;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.MeshSizeExtendFromBoundary = 0;
