// a 1D model: curves with named groups but no surface, so no 2D domain
Point(1) = {0, 0, 0};
Point(2) = {40, 0, 0};
Line(1) = {1, 2};
Physical Point("ends") = {1, 2};
Physical Curve("line") = {1};
