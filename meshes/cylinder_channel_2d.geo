// Steady flow past a cylinder in a channel: the geometry of the Schäfer–Turek benchmark 2D-1
// (Schäfer & Turek 1996), its metres scaled by 1e-3 and written in micrometres for rbc_fem:
//   the channel (0, 2200) x (0, 410) um minus the cylinder of diameter D = 100 um at (200, 200) um.
// Boundaries (physical groups): "inlet" (x = 0), "outlet" (x = 2200), "walls" (y = 0 and y = 410),
// "cylinder"; the cells: "fluid".
//
// This mesh is the coarse mesh T_2h: rbc_fem gives the fine mesh size h (um) as the parser
// variable h (the DefineConstant below takes it) and refines the gmsh mesh once to T_h (§2.3.2).
// The element size is 2h at the cylinder, growing linearly to 8h at 300 um from it (as in
// benchmarks/steady_cylinder.py). Used by the scene rbc_fem/scenes/cylinder_channel_2d.toml.

SetFactory("OpenCASCADE");
DefineConstant[
  h = {5, Min 0.25, Max 50, Name "Parameters/h: FINE mesh size at the cylinder (um); gmsh meshes at 2h"}
];

L = 2200;  H = 410;        // channel
xc = 200;  yc = 200;       // cylinder centre
r = 50;                    // cylinder radius (D = 100)

Rectangle(1) = {0, 0, 0, L, H};
Disk(2) = {xc, yc, 0, r};
BooleanDifference(3) = { Surface{1}; Delete; }{ Surface{2}; Delete; };

e = 1e-3;
inlet[] = Curve In BoundingBox{-e, -e, -e, e, H + e, e};
outlet[] = Curve In BoundingBox{L - e, -e, -e, L + e, H + e, e};
bottom[] = Curve In BoundingBox{-e, -e, -e, L + e, e, e};
top[] = Curve In BoundingBox{-e, H - e, -e, L + e, H + e, e};
cylinder[] = Curve In BoundingBox{xc - r - e, yc - r - e, -e, xc + r + e, yc + r + e, e};

Physical Surface("fluid", 100) = {3};
Physical Curve("inlet", 1) = {inlet[]};
Physical Curve("outlet", 2) = {outlet[]};
Physical Curve("walls", 3) = {bottom[], top[]};
Physical Curve("cylinder", 4) = {cylinder[]};

// T_2h: 2h at the cylinder, 8h from 300 um away
Field[1] = Distance;
Field[1].CurvesList = {cylinder[]};
Field[1].Sampling = 400;
Field[2] = Threshold;
Field[2].InField = 1;
Field[2].SizeMin = 2 * h;
Field[2].SizeMax = 8 * h;
Field[2].DistMin = 0;
Field[2].DistMax = 300;
Background Field = 2;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.MeshSizeExtendFromBoundary = 0;
