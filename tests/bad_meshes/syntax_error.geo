// a .geo with a syntax error (a missing closing brace): gmsh cannot read it
SetFactory("OpenCASCADE");
Rectangle(1) = {0, 0, 0, 40, 10;
Physical Curve("walls") = {1, 3};
