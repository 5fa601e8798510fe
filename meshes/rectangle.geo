// Rectangle [x0, x0+L] x [y0, y0+W] in micrometres, for rbc_fem.
//
// This mesh is the coarse mesh T_2h (element size 2h): load the saved .msh with
//   rbc_fem.domain.from_msh("rectangle.msh", unit="um")
// which refines it once to the fine mesh T_h (dissertation §2.3.2). The same geometry, boundary
// names and periodicity are built by rbc_fem.domain.rectangle_gmsh(L, W, h, periodic_axes=...).
// Parameters (also editable in the GUI's "Parameters" menu):

SetFactory("OpenCASCADE");
DefineConstant[
  L = {80, Min 1, Max 1000, Name "Parameters/1 L: length along x (um)"},
  W = {20, Min 1, Max 1000, Name "Parameters/2 W: width along y (um)"},
  h = {1, Min 0.05, Max 10, Name "Parameters/3 h: FINE mesh size (um); gmsh meshes at 2h"},
  x0 = {0, Name "Parameters/4 x0: origin x (um)"},
  y0 = {0, Name "Parameters/5 y0: origin y (um)"},
  periodic_x = {1, Choices{0, 1}, Name "Parameters/6 periodic in x"},
  periodic_y = {0, Choices{0, 1}, Name "Parameters/7 periodic in y"}
];

Rectangle(1) = {x0, y0, 0, L, W};

eps = 1e-6;
xmin() = Curve In BoundingBox {x0 - eps, y0 - eps, -eps, x0 + eps, y0 + W + eps, eps};
xmax() = Curve In BoundingBox {x0 + L - eps, y0 - eps, -eps, x0 + L + eps, y0 + W + eps, eps};
ymin() = Curve In BoundingBox {x0 - eps, y0 - eps, -eps, x0 + L + eps, y0 + eps, eps};
ymax() = Curve In BoundingBox {x0 - eps, y0 + W - eps, -eps, x0 + L + eps, y0 + W + eps, eps};

If (periodic_x)
  Periodic Curve {xmax()} = {xmin()} Translate {L, 0, 0};
EndIf
If (periodic_y)
  Periodic Curve {ymax()} = {ymin()} Translate {0, W, 0};
EndIf

// Boundary names and tags as in rbc_fem.domain.lattice / rectangle_gmsh
Physical Surface("fluid", 100) = {1};
Physical Curve("xmin", 1) = {xmin()};
Physical Curve("xmax", 2) = {xmax()};
Physical Curve("ymin", 3) = {ymin()};
Physical Curve("ymax", 4) = {ymax()};

// T_2h: uniform element size 2h
Mesh.MeshSizeMin = 2 * h;
Mesh.MeshSizeMax = 2 * h;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.MeshSizeExtendFromBoundary = 0;
