// Body-fitted 2D constricted channel of the dissertation §4.5, in micrometres, for rbc_fem:
//   0 < x < 50,  Y1(x) < y < Y2(x) = -Y1(x),
//   Y1(x) = -(5/2) (1 + exp((5/2)(1 - x/10)))  for 10 <= x <= 40,  -5 elsewhere    (eq. (4.4)),
// i.e. the channel narrows smoothly from width 10 at x = 10 to about 5 at x = 40 and opens again
// abruptly (a step from y = -2.5014 to -5) at x = 40.
//
// This mesh is the coarse mesh T_2h (element size 2h): load the saved .msh with
//   rbc_fem.domain.from_msh("constricted_channel_2d.msh", unit="um")
// which refines it once to T_h (§2.3.2). rbc_fem.domain.constricted_channel_2d(h) builds the same.
// Boundaries: "xmin" (x = 0), "xmax" (x = 50), "wall" (both walls and the steps).

SetFactory("OpenCASCADE");
DefineConstant[
  h = {0.5, Min 0.05, Max 2.5, Name "Parameters/1 h: FINE mesh size (um); gmsh meshes at 2h"},
  periodic_x = {1, Choices{0, 1}, Name "Parameters/2 periodic in x (x = 0 and x = 50 match)"}
];

L = 50;   // channel length
w = 5;    // half width outside the constriction
s0 = 10;  // start of the constriction
s1 = 40;  // end of the constriction (step)

// the curved walls: interpolating splines through points every min(h, 0.25) um
ds = Min(h, 0.25);
n = Ceil((s1 - s0) / ds) + 1;
For i In {0 : n - 1}
  s = s0 + (s1 - s0) * i / (n - 1);
  lo[i] = newp; Point(lo[i]) = {s, -2.5 * (1 + Exp(2.5 * (1 - s / 10))), 0};
EndFor
For i In {0 : n - 1}
  s = s1 - (s1 - s0) * i / (n - 1);
  up[i] = newp; Point(up[i]) = {s, 2.5 * (1 + Exp(2.5 * (1 - s / 10))), 0};
EndFor

pa = newp; Point(pa) = {0, -w, 0};
pb = newp; Point(pb) = {L, -w, 0};
pc = newp; Point(pc) = {L, w, 0};
pd = newp; Point(pd) = {0, w, 0};
sl = newp; Point(sl) = {s1, -w, 0};
sh = newp; Point(sh) = {s1, w, 0};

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

If (periodic_x)
  Periodic Curve {outlet} = {inlet} Translate {L, 0, 0};
EndIf

Physical Surface("fluid", 100) = {1};
Physical Curve("xmin", 1) = {inlet};
Physical Curve("xmax", 2) = {outlet};
Physical Curve("wall", 3) = {w1, w2, w3, w4, w5, w6, w7, w8};

// T_2h: uniform element size 2h
Mesh.MeshSizeMin = 2 * h;
Mesh.MeshSizeMax = 2 * h;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.MeshSizeExtendFromBoundary = 0;
