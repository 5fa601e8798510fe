"""Scene geometry shared by the meshes and the obstacles, without a mesh or a solver (numpy only)."""
